// The top wall (stress and velocity modes) and the kinematic grain flags (DRIVEN, FIXED).
#include <gtest/gtest.h>

#include <random>

#include "backend_conformance.h"

namespace tillsim {
namespace {

using test::add_grain;
using namespace conformance;  // shared scenario builders

TEST(TopWall, StressModeSettlesToSigmaTimesArea) { conformance::stress_wall_settles("cpu"); }

TEST(TopWall, StressModeFollowsTheOscillatingLoad) {
  // A free wall (no grains in reach) accelerates at -sigma(t) A / m_w: check v_z(t) against the
  // integral of the prescribed stress.
  State s = small_packing(2, 3, 3, 1);
  const Real area = s.params.domain.length.x * s.params.domain.length.y;
  s.params.top.mode = int32_t(TopWallMode::kStress);
  s.params.top.z = s.params.domain.length.z;
  s.params.top.mass = 2.0;
  s.params.top.sigma0 = 1.0;
  s.params.top.sigma_amp = 0.5;
  s.params.top.sigma_freq = 50.0;
  const int64_t n = 500;
  auto b = make_backend("cpu");
  b->upload(s);
  b->advance(n);
  const BackendStatus st = b->status();
  const Real t = st.t, w = 2 * kPi * s.params.top.sigma_freq;
  const Real impulse = s.params.top.sigma0 * t + s.params.top.sigma_amp * (1 - std::cos(w * t)) / w;
  const Real vz = -impulse * area / s.params.top.mass;
  EXPECT_NEAR(st.top.vz, vz, 1e-4 * std::abs(vz));
  EXPECT_EQ(st.top.force, 0.0);
}

// The stress's phase 2 pi f t is taken from the double clock, in double, in every build: at
// t = 1e5 s + 1/3 s a float time would be 2.6 ms late (float spacing there 7.8 ms), 0.016 rad.
TEST(TopWall, StressPhaseFromTheDoubleClock) {
  TopWall w;
  w.sigma0 = Real(2);
  w.sigma_amp = Real(0.5);
  w.sigma_freq = Real(1);
  const double t = 1e5 + 1.0 / 3.0;
  const double want = 2.0 + 0.5 * std::sin(2 * 3.14159265358979323846 * t);
  EXPECT_NEAR(double(top_wall_stress(w, t)), want, 2 * std::numeric_limits<Real>::epsilon() * 2.5);
}

TEST(TopWall, VelocityModeMovesAtThePrescribedSpeed) {
  State s = small_packing(3, 4, 4, 2);
  const Real v = -0.02;
  s.params.top.mode = int32_t(TopWallMode::kVelocity);
  s.params.top.velocity = v;
  const Real z0 = top_of(s) + 0.0005;
  s.params.top.z = z0;
  auto b = make_backend("cpu");
  b->upload(s);
  const int64_t n = 5000;  // 4 mm: into the packing
  b->advance(n);
  const BackendStatus st = b->status();
  EXPECT_EQ(st.top.vz, v);
  EXPECT_NEAR(st.top.z, z0 + v * n * s.params.dt, test::roundoff(1e-12));
  EXPECT_GT(st.top.force, 0.0);  // in contact, and the grains did not slow it down
}

TEST(TopWall, FixedModeStaysPut) {
  State s = small_packing(4, 3, 3, 2);
  s.params.top.mode = int32_t(TopWallMode::kFixed);
  s.params.top.z = top_of(s) - 0.001;  // squeezing the top layer
  s.params.top.vz = 0.3;               // ignored in fixed mode
  auto b = make_backend("cpu");
  b->upload(s);
  b->advance(500);
  EXPECT_EQ(b->status().top.z, s.params.top.z);
  EXPECT_EQ(b->status().top.vz, 0.0);
}

TEST(GrainFlags, DrivenFollowProfileFixedDoNotMove) { conformance::driven_and_fixed("cpu"); }

}  // namespace
}  // namespace tillsim
