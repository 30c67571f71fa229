// The slab bookkeeping of a decomposed run (src/mpi/slab_layout.h): who owns a position, which
// positions a neighbour needs as ghosts (periodic images included), the neighbours of a rank,
// the refusals of a decomposition that cannot run, and the grain records that carry a grain
// with its contact history between ranks (GrainStorage).
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "grain_storage.h"
#include "mpi/slab_layout.h"
#include "state_compare.h"
#include "test_support.h"

namespace tillsim {
namespace {

Domain domain(bool periodic) {
  Domain d;
  d.origin = {Real(-1), 0, 0};
  d.length = {Real(4), 1, 1};  // x in [-1, 3)
  d.periodic_x = periodic ? 1 : 0;
  return d;
}

TEST(SlabLayout, OwnerIsTheSlabHoldingX) {
  const SlabLayout l(domain(true), 4);  // slabs 1 m wide from x = -1
  EXPECT_EQ(l.owner(Real(-1)), 0);
  EXPECT_EQ(l.owner(Real(-0.01)), 0);
  EXPECT_EQ(l.owner(Real(0)), 1);
  EXPECT_EQ(l.owner(Real(1.5)), 2);
  EXPECT_EQ(l.owner(Real(2.999)), 3);
  // Outside a bounded axis (a grain pressed into a side wall): the end slab on its side.
  EXPECT_EQ(l.owner(Real(-1.2)), 0);
  EXPECT_EQ(l.owner(Real(3.2)), 3);
  EXPECT_EQ(l.owner(std::numeric_limits<Real>::quiet_NaN()), 0);
}

TEST(SlabLayout, GhostsAreTheGrainsWithinTheRangeOfASlabByTheMinimumImage) {
  const SlabLayout p(domain(true), 4), b(domain(false), 4);
  const Real range = Real(0.25);
  // Slab 1 is [0, 1): a grain at 1.2 is near it, one at 1.3 is not.
  EXPECT_TRUE(p.near(Real(1.2), 1, range));
  EXPECT_FALSE(p.near(Real(1.3), 1, range));
  EXPECT_TRUE(p.near(Real(-0.2), 1, range));
  // Slab 0 is [-1, 0): across the periodic boundary a grain at 2.8 is 0.2 from it.
  EXPECT_TRUE(p.near(Real(2.8), 0, range));
  EXPECT_FALSE(b.near(Real(2.8), 0, range));  // no image on a bounded axis
  EXPECT_TRUE(p.near(Real(-0.9), 3, range));
  EXPECT_FALSE(p.near(Real(-0.7), 3, range));
  // The end slabs of a bounded axis reach beyond its ends.
  EXPECT_TRUE(b.near(Real(3.5), 3, range));
  EXPECT_TRUE(b.near(Real(-1.5), 0, range));
}

TEST(SlabLayout, NeighboursEachOnce) {
  const SlabLayout p4(domain(true), 4), b4(domain(false), 4), p2(domain(true), 2), one(domain(true), 1);
  EXPECT_EQ(p4.neighbours(0), (std::vector<int>{3, 1}));
  EXPECT_EQ(p4.neighbours(3), (std::vector<int>{2, 0}));
  EXPECT_EQ(b4.neighbours(0), (std::vector<int>{1}));
  EXPECT_EQ(b4.neighbours(3), (std::vector<int>{2}));
  EXPECT_EQ(p2.neighbours(0), (std::vector<int>{1}));  // left and right are the same rank
  EXPECT_TRUE(one.neighbours(0).empty());
}

TEST(SlabLayout, ADecompositionThatCannotRunIsRefusedInOneLine) {
  State s = test::settling_packing(1, 6, 6, 3);  // x: 0.12 m, r about 0.01 m
  BackendOptions o;
  o.skin = 0.1;
  o.mpi_ranks = 1;
  EXPECT_EQ(decomposition_problem(s, o, "in.bin"), "");
  o.mpi_ranks = 5;  // 0.024 m slabs, the range 2 r_max 1.1 = 0.0224 m
  EXPECT_EQ(decomposition_problem(s, o, "in.bin"), "");
  o.mpi_ranks = 6;  // 0.02 m slabs
  const std::string thin = decomposition_problem(s, o, "in.bin");
  EXPECT_NE(thin.find("in.bin: 6 MPI ranks cut domain/length x = 0.12 m into slabs 0.02 m wide"), std::string::npos)
      << thin;
  EXPECT_NE(thin.find("use at most 5 ranks"), std::string::npos) << thin;
  EXPECT_EQ(thin.find('\n'), std::string::npos);
  o.mpi_ranks = 2;
  s.params.fluid.enabled = 1;
  const std::string fluid = decomposition_problem(s, o, "in.bin");
  EXPECT_EQ(fluid.rfind("in.bin: fluid/enabled = 1: the pore-pressure stage does not run decomposed", 0), 0u) << fluid;
}

// Records of every grain, packed in reverse slot order and loaded into a new storage, give back
// the state (every field, the history rows of each grain in their order); record_x reads x; a
// storage of kept grains and records is the one of all their records.
TEST(GrainRecords, ARecordCarriesEveryFieldAndTheHistory) {
  const State s = test::run_cpu(test::settling_packing(4), 60);
  ASSERT_GT(s.history.partner.size(), s.grains.size());  // contacts with history
  GrainStorage a;
  a.load(s);
  std::vector<uint32_t> reversed(a.size());  // slots no longer ids, history columns not slots
  for (uint32_t k = 0; k < a.size(); ++k) reversed[k] = a.size() - 1 - k;
  a.reorder(reversed);
  std::vector<unsigned char> records;
  for (uint32_t k = a.size(); k-- > 0;) a.append_record(k, records);
  const size_t rb = GrainStorage::record_bytes(s.params.max_contacts);
  ASSERT_EQ(records.size(), rb * a.size());
  for (uint32_t k = 0; k < a.size(); ++k)
    EXPECT_EQ(GrainStorage::record_x(records.data() + size_t(k) * rb), s.grains.x[k]);  // (slot a.size()-1-k)
  GrainStorage b;
  b.load_records(records.data(), a.size(), s.params.max_contacts);
  State back = s;
  b.store(back);
  test::expect_states_equal(s, back, "through records");

  // The even slots kept in place, the odd ones as records: the storage of all of them as records.
  std::vector<uint32_t> keep;
  std::vector<unsigned char> odd, all;
  for (uint32_t k = 0; k < a.size(); k += 2) keep.push_back(k);
  for (uint32_t k : keep) a.append_record(k, all);
  for (uint32_t k = 1; k < a.size(); k += 2) a.append_record(k, odd);
  all.insert(all.end(), odd.begin(), odd.end());
  GrainStorage mixed, packed;
  mixed.load_kept_and_records(a, keep, odd.data(), uint32_t(odd.size() / rb));
  packed.load_records(all.data(), a.size(), s.params.max_contacts);
  State from_mixed = s, from_packed = s;
  mixed.store(from_mixed);
  packed.store(from_packed);
  test::expect_states_equal(from_packed, from_mixed, "kept and records");
  test::expect_states_equal(s, from_mixed, "kept and records against the state");
}

}  // namespace
}  // namespace tillsim
