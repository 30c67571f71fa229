// Physics verification: a grain resting on the floor carries its weight; a grain sliding on the
// floor decelerates at mu g (and spins up at 5 mu g / (2 r)) until rolling sets in.
#include "backend_conformance.h"

namespace tillsim {
namespace {

TEST(RestingGrain, WallForceEqualsWeight) { conformance::resting_grain("cpu"); }

TEST(RestingGrain, SlidingGrainDeceleratesAtMuG) {
  State s = test::empty_state({0, 0, 0}, {0.1, 0.1, 0.1}, true);
  const Real r = 0.01, g = 9.81, mu = 0.3, v0 = 1.0;
  s.params.material.E = 1e6;
  s.params.material.mu = mu;
  s.params.gravity = {0, 0, -g};
  s.params.bottom_wall = 1;
  const Real k = contact_stiffness(s.params.material.E, r, r);
  test::add_grain(s, {0.02, 0.05, r}, r);
  const Real m = test::mass_of(s, 0);
  s.grains.z[0] = r - m * g / k;  // at its static overlap: no bounce
  s.grains.vx[0] = v0;
  s.params.material.gamma_n = std::sqrt(k * m);
  s.params.dt = Real(0.07) * test::time_scale(s);
  // The slip phase lasts 2 v0 / (7 mu g) ~ 0.1 s; look at its first fifth.
  const Real t_slip = 2 * v0 / (7 * mu * g);
  const int64_t n = int64_t(0.2 * t_slip / s.params.dt);
  auto b = make_backend("cpu");
  const State e = test::run(*b, s, n);
  const Real t = e.time.t;
  EXPECT_NEAR(t, n * s.params.dt, test::roundoff(1e-12));
  const Real decel = (v0 - e.grains.vx[0]) / t;
  EXPECT_NEAR(decel, mu * g, 0.02 * mu * g);
  const Real spin_up = e.grains.wy[0] / t;  // +y: rolling forward along +x
  EXPECT_NEAR(spin_up, 2.5 * mu * g / r, 0.02 * 2.5 * mu * g / r);
  EXPECT_NEAR(e.grains.vy[0], 0, test::roundoff(1e-12));
  EXPECT_NEAR(e.grains.fz[0], m * g, 0.01 * m * g);  // still on the floor
  // Still slipping: the contact point moves forward.
  EXPECT_GT(e.grains.vx[0] - r * e.grains.wy[0], 0.5 * v0);
  // Long after: rolling without slip at 5/7 v0 (the tangential spring keeps it rolling).
  const State late = test::run(*b, s, int64_t(2.0 * t_slip / s.params.dt));
  EXPECT_NEAR(late.grains.vx[0], 5.0 / 7.0 * v0, 0.02 * v0);
  EXPECT_NEAR(late.grains.vx[0], r * late.grains.wy[0], 0.02 * v0);
}

}  // namespace
}  // namespace tillsim
