// A run of 2N steps equals N steps + restart + N steps, bit for bit (through the State and through
// a file); the same input gives the same bits; exceeding max_contacts is an error that says so.
#include "backend_conformance.h"

#if defined(_OPENMP)
#include <omp.h>
#endif

namespace tillsim {
namespace {

TEST(Restart, TwoNStepsEqualNPlusRestartPlusN) {
  const State end = conformance::restart_equals_uninterrupted("cpu", 200);
  // The scenario exercised what a restart must carry: contacts with history, the top wall, the
  // driven layer.
  EXPECT_GT(end.history.partner.size(), end.grains.size());
  size_t top = 0, nonzero = 0;
  for (size_t k = 0; k < end.history.partner.size(); ++k) {
    top += end.history.partner[k] == kWallPartnerBase + uint32_t(kWallTop);
    nonzero += end.history.dx[k] != 0;
  }
  EXPECT_GT(top, 0u);
  EXPECT_GT(nonzero, end.grains.size());
  EXPECT_NE(end.params.top.vz, 0.0);
}

// set_params may change the top wall or the material, not what sizes the uploaded storage.
TEST(Restart, SetParamsRefusesStorageChanges) {
  const State s = test::settling_packing(3);
  auto b = make_backend("cpu");
  b->upload(s);
  SimParams p = s.params;
  p.top.sigma0 = 1234;
  EXPECT_NO_THROW(b->set_params(p));
  SimParams more = s.params;
  more.max_contacts += 8;
  EXPECT_THROW(b->set_params(more), RunError);
  SimParams wider = s.params;
  wider.domain.length.x *= 2;
  EXPECT_THROW(b->set_params(wider), RunError);
}

TEST(Restart, ChainOfShortRunsEqualsOneRun) {
  const State s = test::settling_packing(8);
  const State ref = test::run_cpu(s, 150);
  State chained = s;
  for (int64_t n : {1, 1, 7, 41, 100}) chained = test::run_cpu(chained, n);
  ASSERT_EQ(chained.time.step, 150);
  test::expect_states_equal(ref, chained);
}

TEST(Restart, HistoryMatters) {
  // Negative control: a restart that loses the tangential history is not exact, so the tests
  // above would notice a backend or a file that drops it.
  const State s = test::settling_packing(5);
  const State ref = test::run_cpu(s, 200);
  State mid = test::run_cpu(s, 100);
  for (Real& d : mid.history.dx) d = 0;
  const State lossy = test::run_cpu(mid, 100);
  size_t differ = 0;
  for (size_t i = 0; i < ref.grains.size(); ++i) differ += ref.grains.x[i] != lossy.grains.x[i];
  EXPECT_GT(differ, ref.grains.size() / 2);
}

TEST(Restart, SameInputSameBits) { conformance::deterministic("cpu"); }

#if defined(_OPENMP)
TEST(Restart, ThreadCountDoesNotChangeBits) {
  const State s = test::settling_packing(13);
  const int saved = omp_get_max_threads();
  omp_set_num_threads(1);
  const State one = test::run_cpu(s, 200);
  omp_set_num_threads(3);
  const State three = test::run_cpu(s, 200);
  omp_set_num_threads(saved);
  test::expect_states_equal(one, three);
}
#endif

TEST(Restart, HistoryCopiesStayExactNegatives) {
  const State e = test::run_cpu(test::settling_packing(3), 300);
  const ContactHistory& h = e.history;
  size_t pairs = 0;
  for (uint32_t i = 0; i < e.grains.size(); ++i)
    for (uint64_t k = h.offset[i]; k < h.offset[i + 1]; ++k) {
      const uint32_t j = h.partner[k];
      if (is_wall_partner(j)) continue;
      bool found = false;
      for (uint64_t q = h.offset[j]; q < h.offset[j + 1]; ++q)
        if (h.partner[q] == i) {
          found = true;
          EXPECT_EQ(h.dx[k], -h.dx[q]);
          EXPECT_EQ(h.dy[k], -h.dy[q]);
          EXPECT_EQ(h.dz[k], -h.dz[q]);
        }
      EXPECT_TRUE(found) << i << "-" << j;
      ++pairs;
    }
  EXPECT_GT(pairs, e.grains.size());
}

TEST(Restart, ContactOverflowAtUpload) {
  State s = test::empty_state({0, 0, 0}, {0.2, 0.2, 0.2}, true);
  s.params.max_contacts = 2;
  const Real r = 0.01;
  test::add_grain(s, test::v3(0.1, 0.1, 0.1), r);
  test::add_grain(s, test::v3(0.1 + 1.9 * r, 0.1, 0.1), r);
  test::add_grain(s, test::v3(0.1 - 1.9 * r, 0.1, 0.1), r);
  test::add_grain(s, test::v3(0.1, 0.1 - 1.9 * r, 0.1), r);
  s.params.dt = 0.07 * test::time_scale(s);
  try {
    make_backend("cpu")->upload(s);
    FAIL() << "no error";
  } catch (const RunError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("max_contacts"), std::string::npos) << m;
    EXPECT_NE(m.find("grain 0 has 3 contacts"), std::string::npos) << m;
  }
}

TEST(Restart, ContactOverflowDuringRun) {
  // Three grains converge on grain 0 (max_contacts = 2): no contact at upload, three at once later.
  State s = test::empty_state({0, 0, 0}, {0.2, 0.2, 0.2}, true);
  s.params.max_contacts = 2;
  const Real r = 0.01, gap = 0.05 * r;
  test::add_grain(s, test::v3(0.1, 0.1, 0.1), r);
  test::add_grain(s, test::v3(0.1 + 2 * r + gap, 0.1, 0.1), r, {-1, 0, 0});
  test::add_grain(s, test::v3(0.1 - 2 * r - gap, 0.1, 0.1), r, {1, 0, 0});
  test::add_grain(s, test::v3(0.1, 0.1 + 2 * r + gap, 0.1), r, {0, -1, 0});
  s.params.dt = 0.07 * test::time_scale(s);
  auto b = make_backend("cpu");
  ASSERT_NO_THROW(b->upload(s));
  EXPECT_EQ(b->status().max_contacts_seen, 0u);
  try {
    b->advance(1000);
    FAIL() << "no error";
  } catch (const RunError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("max_contacts = 2"), std::string::npos) << m;
    EXPECT_NE(m.find("grain 0 has 3 contacts at step"), std::string::npos) << m;
  }
}

}  // namespace
}  // namespace tillsim
