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

// With a fluid grid the slabs are whole cell columns: 7 columns of 4/7 m over 3 ranks are
// [0, 2), [2, 4), [4, 7), and a grain belongs to the slab of its cell.
TEST(SlabLayout, WithAFluidGridTheSlabsAreWholeCells) {
  const SlabLayout l(domain(true), 3, 7), b(domain(false), 3, 7);
  EXPECT_EQ(l.first_cell(0), 0);
  EXPECT_EQ(l.first_cell(1), 2);
  EXPECT_EQ(l.first_cell(2), 4);
  EXPECT_EQ(l.first_cell(3), 7);
  const Real h = Real(4) / Real(7);
  EXPECT_EQ(l.owner(Real(-1)), 0);
  EXPECT_EQ(l.owner(Real(-1) + Real(1.99) * h), 0);
  EXPECT_EQ(l.owner(Real(-1) + Real(2.01) * h), 1);
  EXPECT_EQ(l.owner(Real(-1) + Real(3.99) * h), 1);
  EXPECT_EQ(l.owner(Real(-1) + Real(4.01) * h), 2);
  EXPECT_EQ(l.owner(Real(2.999)), 2);
  EXPECT_EQ(b.owner(Real(-1.2)), 0);
  EXPECT_EQ(b.owner(Real(3.2)), 2);
  EXPECT_EQ(l.owner(std::numeric_limits<Real>::quiet_NaN()), 0);
  // Ghosts are measured from the cell faces: slab 1 is [-1 + 2h, -1 + 4h).
  EXPECT_TRUE(l.near(Real(-1) + Real(4.2) * h, 1, Real(0.25) * h));
  EXPECT_FALSE(l.near(Real(-1) + Real(4.3) * h, 1, Real(0.25) * h));
  EXPECT_TRUE(l.near(Real(-1) + Real(1.8) * h, 1, Real(0.25) * h));
  EXPECT_FALSE(l.near(Real(-1) + Real(1.7) * h, 1, Real(0.25) * h));
  // Every cell centre belongs to the slab of its column, on any rank count up to the columns.
  for (int p = 1; p <= 7; ++p) {
    const SlabLayout q(domain(false), p, 7);
    for (int q_ = 0; q_ < p; ++q_)
      for (int32_t i = q.first_cell(q_); i < q.first_cell(q_ + 1); ++i)
        EXPECT_EQ(q.owner(Real(-1) + (Real(i) + Real(0.5)) * h), q_) << p << " ranks, column " << i;
  }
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
}

// With the fluid the slabs are whole cells: 5 cells of 0.024 m along 0.12 m run on up to 5 ranks
// (one cell is wider than the range 0.0224 m); 6 ranks would leave a slab without a cell.
TEST(SlabLayout, AFluidDecompositionThatCannotRunIsRefusedInOneLine) {
  State s = test::settling_packing(1, 6, 6, 3);  // x: 0.12 m, r about 0.01 m
  s.params.fluid.enabled = 1;
  s.params.fluid.nx = 5, s.params.fluid.ny = 5, s.params.fluid.nz = 3;
  BackendOptions o;
  o.skin = 0.1;
  for (int p : {1, 2, 3, 5}) {
    o.mpi_ranks = p;
    EXPECT_EQ(decomposition_problem(s, o, "in.bin"), "") << p << " ranks";
  }
  o.mpi_ranks = 6;
  const std::string none = decomposition_problem(s, o, "in.bin");
  EXPECT_EQ(none.rfind("in.bin: 6 MPI ranks cut the 5 fluid cells along x (fluid/grid, 0.024 m each) into slabs of "
                       "whole cells, the thinnest 0 cells = 0 m wide",
                       0),
            0u)
      << none;
  EXPECT_NE(none.find("use at most 5 ranks"), std::string::npos) << none;
  EXPECT_EQ(none.find('\n'), std::string::npos);
  // 4 cells of 0.03 m over 3 ranks: slabs of 1, 1 and 2 cells, 0.03 m; a range of 0.033 m (skin
  // 0.65) needs 2 cells a slab: at most 2 ranks.
  s.params.fluid.nx = 4;
  o.mpi_ranks = 3;
  o.skin = 0.65;
  const std::string thin = decomposition_problem(s, o, "in.bin");
  EXPECT_NE(thin.find("the thinnest 1 cells = 0.03 m wide, thinner than the contact range"), std::string::npos) << thin;
  EXPECT_NE(thin.find("use at most 2 ranks"), std::string::npos) << thin;
  // A skin of the whole diameter on cells of one diameter: a grain drifts half a cell.
  s.params.fluid.nx = 6;  // 0.02 m, about 2 r_max
  for (Real& r : s.grains.radius) r = Real(0.01);
  o.skin = 1;
  o.mpi_ranks = 2;
  const std::string drift = decomposition_problem(s, o, "in.bin");
  EXPECT_EQ(drift.rfind("in.bin: --skin 1 lets a grain drift 0.01 m between list builds, half a fluid cell", 0), 0u)
      << drift;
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
