// The conformance suite, once per backend. CUDA cases skip where CUDA is not compiled in or no
// device is usable; CPU-GPU parity lives in its own suite.
#include "backend_conformance.h"

namespace tillsim {
namespace {

class Conformance : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    std::string why;
    if (!conformance::try_backend(GetParam(), &why)) GTEST_SKIP() << GetParam() << " backend unavailable: " << why;
  }
};

TEST_P(Conformance, NameMatches) { EXPECT_EQ(make_backend(GetParam())->name(), GetParam()); }

TEST_P(Conformance, RestingGrainCarriesItsWeight) { conformance::resting_grain(GetParam()); }

TEST_P(Conformance, SameInputSameBits) { conformance::deterministic(GetParam()); }

TEST_P(Conformance, RestartEqualsUninterruptedRun) { conformance::restart_equals_uninterrupted(GetParam()); }

TEST_P(Conformance, ContactsMatchBruteForceSearch) {
  for (uint64_t seed : {1u, 2u, 3u}) conformance::contacts_match_brute_force(GetParam(), seed);
}

TEST_P(Conformance, CollisionConservesMomenta) { conformance::collision_conserves_momenta(GetParam()); }

TEST_P(Conformance, StressWallSettles) { conformance::stress_wall_settles(GetParam()); }

TEST_P(Conformance, DrivenAndFixedGrains) { conformance::driven_and_fixed(GetParam()); }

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
  auto b = make_backend(GetParam());
  try {
    b->upload(s);
    b->advance(1);
    FAIL() << "no error for 3 contacts with max_contacts = 2";
  } catch (const RunError& e) {
    EXPECT_NE(std::string(e.what()).find("max_contacts"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("grain 0"), std::string::npos) << e.what();
  }
}

INSTANTIATE_TEST_SUITE_P(Backends, Conformance, ::testing::Values(std::string("cpu"), std::string("cuda")),
                         [](const ::testing::TestParamInfo<std::string>& i) { return i.param; });

}  // namespace
}  // namespace tillsim
