// The conformance suite, once per backend. CUDA cases skip where CUDA is not compiled in or no
// device is usable; CPU-GPU parity lives in its own suite.
#include <memory>

#include "backend_conformance.h"
#include "backend_spec.h"

namespace tillsim {
namespace {

// Parameter: a backend name, or "cuda:GATHER" for the CUDA backend with a chosen contact gather
// (backend_spec.h); each body makes its backends from it.
class Conformance : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    std::string why;
    if (!conformance::try_backend(backend(), &why)) GTEST_SKIP() << backend() << " backend unavailable: " << why;
  }
  const std::string& backend() const { return GetParam(); }
};

TEST_P(Conformance, NameMatches) { EXPECT_EQ(test::make_backend_of(backend())->name(), test::backend_of(backend())); }

TEST_P(Conformance, RestingGrainCarriesItsWeight) { conformance::resting_grain(backend()); }

TEST_P(Conformance, SameInputSameBits) { conformance::deterministic(backend()); }

TEST_P(Conformance, RestartEqualsUninterruptedRun) { conformance::restart_equals_uninterrupted(backend()); }

TEST_P(Conformance, HistoryLayoutDoesNotChangeResults) { conformance::history_layout_invisible(backend()); }

TEST_P(Conformance, ContactsMatchBruteForceSearch) {
  for (uint64_t seed : {1u, 2u, 3u}) conformance::contacts_match_brute_force(backend(), seed);
}

TEST_P(Conformance, CollisionConservesMomenta) { conformance::collision_conserves_momenta(backend()); }

TEST_P(Conformance, StressWallSettles) { conformance::stress_wall_settles(backend()); }

TEST_P(Conformance, DrivenAndFixedGrains) { conformance::driven_and_fixed(backend()); }

TEST_P(Conformance, TopWallFriction) { conformance::top_wall_friction(backend()); }

TEST_P(Conformance, ClockIsADoubleSumOfSteps) { conformance::clock_keeps_time(backend()); }

TEST_P(Conformance, PrescribedWallKeepsItsPace) { conformance::prescribed_wall_keeps_pace(backend()); }

TEST_P(Conformance, ContactOverflowIsAnError) {
  // A grain overlapping three others with max_contacts = 2.
  State s = test::empty_state({0, 0, 0}, {0.2, 0.2, 0.2}, true);
  s.params.max_contacts = 2;
  const Real r = 0.01;
  test::add_grain(s, test::v3(0.1, 0.1, 0.1), r);
  test::add_grain(s, test::v3(0.1 + 1.9 * r, 0.1, 0.1), r);
  test::add_grain(s, test::v3(0.1 - 1.9 * r, 0.1, 0.1), r);
  test::add_grain(s, test::v3(0.1, 0.1 + 1.9 * r, 0.1), r);
  s.params.dt = 0.07 * test::time_scale(s);
  auto b = test::make_backend_of(backend());
  try {
    b->upload(s);
    b->advance(1);
    FAIL() << "no error for 3 contacts with max_contacts = 2";
  } catch (const RunError& e) {
    EXPECT_NE(std::string(e.what()).find("max_contacts"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("grain 0"), std::string::npos) << e.what();
  }
}

INSTANTIATE_TEST_SUITE_P(Backends, Conformance,
                         ::testing::Values(std::string("cpu"), std::string("cpu:verlet"), std::string("cuda"),
                                           std::string("cuda:thread"), std::string("cuda:lanes8"),
                                           std::string("cuda:warp"), std::string("cuda:verlet")),
                         [](const ::testing::TestParamInfo<std::string>& i) {
                           std::string name = i.param;
                           std::replace(name.begin(), name.end(), ':', '_');
                           return name;
                         });

}  // namespace
}  // namespace tillsim
