// The top wall (stress and velocity modes) and the kinematic grain flags (DRIVEN, FIXED).
#include <gtest/gtest.h>

#include <random>

#include "test_support.h"

namespace tillsim {
namespace {

using test::add_grain;

// A small damped packing in a periodic box on the bottom plane: nx x ny x nz grains.
State small_packing(uint64_t seed, int nx, int ny, int nz) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  const Real r0 = 0.01, spacing = 2.05 * r0;
  State s = test::empty_state({0, 0, 0}, {nx * spacing, ny * spacing, (nz + 3) * spacing}, true);
  s.params.material.E = 1e6;
  s.params.material.mu = 0.3;
  s.params.gravity = {0, 0, -9.81};
  s.params.bottom_wall = 1;
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i)
        add_grain(s,
                  {(i + 0.5 + 0.1 * u(rng)) * spacing, (j + 0.5 + 0.1 * u(rng)) * spacing,
                   r0 + k * spacing + 0.1 * r0 * std::abs(u(rng))},
                  r0 * (1 + 0.02 * u(rng)));
  const Real k = contact_stiffness(s.params.material.E, r0, r0);
  const Real m = grain_mass(r0, s.params.material.rho_s);
  s.params.material.gamma_n = 0.5 * std::sqrt(k * m);
  s.params.dt = 0.07 * test::time_scale(s);
  return s;
}

Real top_of(const State& s) {
  Real z = 0;
  for (size_t i = 0; i < s.grains.size(); ++i) z = std::max(z, s.grains.z[i] + s.grains.radius[i]);
  return z;
}

TEST(TopWall, StressModeSettlesToSigmaTimesArea) {
  State s = small_packing(1, 4, 4, 3);
  const Real area = s.params.domain.length.x * s.params.domain.length.y;
  const Real m = grain_mass(0.01, s.params.material.rho_s);
  s.params.top.mode = int32_t(TopWallMode::kStress);
  s.params.top.z = top_of(s) + 0.002;
  s.params.top.mass = 4 * m;
  // About ten times the packing's weight: the load, not gravity, sets the contact forces.
  s.params.top.sigma0 = 10 * m * 9.81 * s.grains.size() / area;
  auto b = make_backend("cpu");
  b->upload(s);
  b->advance(20000);
  const BackendStatus st = b->status();
  const Real target = s.params.top.sigma0 * area;
  EXPECT_NEAR(st.top.force, target, 0.02 * target);
  EXPECT_LT(st.top.z, s.params.top.z);  // it came down onto the grains
  EXPECT_NEAR(st.top.vz, 0, 1e-3);
  State e = s;
  b->download(e);
  EXPECT_EQ(e.params.top.force, st.top.force);
  EXPECT_EQ(e.params.top.z, st.top.z);
}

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
  EXPECT_NEAR(st.top.z, z0 + v * n * s.params.dt, 1e-12);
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

Real expected_profile(Real y) {  // the table set below, evaluated independently
  const Real y0 = 0.02, y1 = 0.04, y2 = 0.06, v0 = 0.0, v1 = 0.01, v2 = 0.05;
  if (y <= y0) return v0;
  if (y <= y1) return v0 + (v1 - v0) * (y - y0) / (y1 - y0);
  if (y <= y2) return v1 + (v2 - v1) * (y - y1) / (y2 - y1);
  return v2;
}

TEST(GrainFlags, DrivenFollowProfileFixedDoNotMove) {
  State s = small_packing(5, 4, 4, 4);
  s.params.profile.n = 3;
  const Real py[] = {0.02, 0.04, 0.06}, pv[] = {0.0, 0.01, 0.05};
  for (int k = 0; k < 3; ++k) s.params.profile.y[k] = py[k], s.params.profile.vx[k] = pv[k];
  const size_t n = s.grains.size(), layer = 16;
  for (size_t i = 0; i < layer; ++i) s.grains.flags[i] = kFlagFixed;          // bottom layer
  for (size_t i = n - layer; i < n; ++i) s.grains.flags[i] = kFlagDriven;     // top layer
  s.grains.vx[0] = 1.0;  // a FIXED grain's initial velocity is overridden
  s.grains.wz[n - 1] = 5.0;
  s.params.top.mode = int32_t(TopWallMode::kStress);
  s.params.top.z = top_of(s) + 0.001;
  s.params.top.mass = 0.05;
  s.params.top.sigma0 = 100;
  const int64_t steps = 400;
  const State e = test::run_cpu(s, steps);
  const Real t = e.time.t;
  size_t vertical = 0, crossed = 0;
  for (size_t i = 0; i < layer; ++i) {
    EXPECT_EQ(e.grains.x[i], s.grains.x[i]);
    EXPECT_EQ(e.grains.y[i], s.grains.y[i]);
    EXPECT_EQ(e.grains.z[i], s.grains.z[i]);
    for (const auto* v : {&e.grains.vx, &e.grains.vy, &e.grains.vz, &e.grains.wx, &e.grains.wy, &e.grains.wz})
      EXPECT_EQ((*v)[i], 0.0) << "fixed grain " << i;
  }
  for (size_t i = n - layer; i < n; ++i) {
    const Real vx = expected_profile(s.grains.y[i]);
    EXPECT_NEAR(e.grains.vx[i], vx, 1e-15) << "driven grain " << i;
    EXPECT_EQ(e.grains.vy[i], 0.0);
    EXPECT_EQ(e.grains.y[i], s.grains.y[i]);
    EXPECT_EQ(e.grains.wx[i], 0.0);
    EXPECT_EQ(e.grains.wy[i], 0.0);
    EXPECT_EQ(e.grains.wz[i], 0.0);
    const Real L = s.params.domain.length.x;
    Real dx = e.grains.x[i] - s.grains.x[i];
    if (dx < -L / 2) dx += L, ++crossed;
    EXPECT_NEAR(dx, vx * t, 1e-12) << "driven grain " << i;
    vertical += e.grains.z[i] != s.grains.z[i];
  }
  EXPECT_EQ(vertical, layer);  // z stays free
  // The table spans all three branches: below, inside and beyond it.
  size_t below = 0, inside = 0, beyond = 0;
  for (size_t i = n - layer; i < n; ++i) {
    below += s.grains.y[i] <= py[0];
    beyond += s.grains.y[i] > py[2];
    inside += s.grains.y[i] > py[0] && s.grains.y[i] <= py[2];
  }
  EXPECT_GT(below, 0u);
  EXPECT_GT(inside, 0u);
  EXPECT_GT(beyond, 0u);
  (void)crossed;
}

}  // namespace
}  // namespace tillsim
