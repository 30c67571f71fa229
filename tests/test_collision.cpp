// Physics verification: elastic two-grain collisions (no gravity, no walls in reach).
// Velocity Verlet conserves a shadow energy: the energy error is O(dt^2) and returns to a small
// residue after the collision; momentum and angular momentum are conserved to round-off.
#include <gtest/gtest.h>

#include <type_traits>

#include "backend_conformance.h"

namespace tillsim {
namespace {

using test::add_grain;
using namespace conformance;  // shared scenario builders

Real elastic_energy(const State& s) {
  const GrainArrays& g = s.grains;
  const Real dx = g.x[0] - g.x[1], dy = g.y[0] - g.y[1], dz = g.z[0] - g.z[1];
  const Real delta = g.radius[0] + g.radius[1] - std::sqrt(dx * dx + dy * dy + dz * dz);
  if (delta <= 0) return 0;
  return Real(0.5) * contact_stiffness(s.params.material.E, g.radius[0], g.radius[1]) * delta * delta;
}

struct EnergyRecord {
  Real max_error = 0;   // max over full steps of |E(t) - E(0)| / E(0), E = kinetic + elastic
  Real post_error = 0;  // (E_kin(end) - E(0)) / E(0), after the grains separated
  State end;
};

EnergyRecord run_recording(const Collision& c) {
  auto b = make_backend("cpu");
  b->upload(c.s);
  const Real e0 = test::kinetic_energy(c.s) + elastic_energy(c.s);
  EnergyRecord rec;
  rec.end = c.s;
  bool touched = false;
  for (int64_t k = 0; k < c.steps; ++k) {
    b->advance(1);
    b->download(rec.end);
    touched = touched || elastic_energy(rec.end) > 0;
    rec.max_error =
        std::max(rec.max_error, std::abs(test::kinetic_energy(rec.end) + elastic_energy(rec.end) - e0) / e0);
  }
  EXPECT_TRUE(touched);
  EXPECT_EQ(elastic_energy(rec.end), 0.0) << "collision not over";
  rec.post_error = (test::kinetic_energy(rec.end) - e0) / e0;
  return rec;
}

class ElasticCollision : public ::testing::TestWithParam<Real> {};  // impact parameter

TEST_P(ElasticCollision, EnergyErrorIsSecondOrder) {
  const Real b = GetParam();
  // dt = t_c/30, t_c/60, t_c/120, contact starting on the step grid: the energy error during the
  // collision is the clean O(dt^2) shadow-energy deviation.
  const EnergyRecord e1 = run_recording(make_collision(b, 0, 0, 30));
  const EnergyRecord e2 = run_recording(make_collision(b, 0, 0, 60));
  const EnergyRecord e3 = run_recording(make_collision(b, 0, 0, 120));
  const Collision c = make_collision(b, 0, 0, 30);
  const Real wdt2 = c.k / c.m_eff * c.s.params.dt * c.s.params.dt;  // (omega dt)^2
  EXPECT_LT(e1.max_error, 0.5 * wdt2);
  EXPECT_GT(e1.max_error / e2.max_error, 3.0);
  EXPECT_LT(e1.max_error / e2.max_error, 5.0);
  EXPECT_GT(e2.max_error / e3.max_error, 3.0);
  EXPECT_LT(e2.max_error / e3.max_error, 5.0);
  // After the collision the residue is smaller still and shrinks at least like dt^2.
  EXPECT_LT(std::abs(e1.post_error), 0.2 * wdt2);
  EXPECT_LT(std::abs(e2.post_error), 0.2 * wdt2 / 4);
  if (std::is_same<Real, double>::value) {  // in float the finest residue is round-off
    EXPECT_GT(std::abs(e2.post_error) / std::abs(e3.post_error), 3.0);
  }
  // mu = 0: no tangential force, no spin.
  for (const State* s : {&e1.end, &e2.end, &e3.end})
    for (int i = 0; i < 2; ++i) {
      EXPECT_EQ(s->grains.wx[i], 0.0);
      EXPECT_EQ(s->grains.wy[i], 0.0);
      EXPECT_EQ(s->grains.wz[i], 0.0);
    }
  // A contact starting between steps still conserves energy to O((omega dt)^2).
  const EnergyRecord off = run_recording(make_collision(b, 0.37 * 1e-3, 0, 60));
  EXPECT_LT(std::abs(off.post_error), 0.2 * wdt2 / 4);
}

INSTANTIATE_TEST_SUITE_P(HeadOnAndOblique, ElasticCollision, ::testing::Values(0.0, 0.5, 0.8));

TEST(Collision, MomentumAndAngularMomentumConservedWithFriction) { conformance::collision_conserves_momenta("cpu"); }

TEST(Collision, FrictionlessObliqueCollisionConservesEnergy) {
  const EnergyRecord e = run_recording(make_collision(0.7, 1e-4, 0, 100));
  EXPECT_LT(std::abs(e.post_error), 1e-3);
  // The grains separated along a new direction: a real oblique collision.
  EXPECT_GT(std::abs(e.end.grains.vy[0]), 0.05);
}

TEST(Collision, NormalDampingDissipates) {
  // With gamma_n > 0 the collision is inelastic: energy goes down, and more with more damping.
  Real previous = 1;
  for (Real zeta : {0.05, 0.2, 0.5}) {
    Collision c = make_collision(0, 2e-4, 0.5, 60);
    c.s.params.material.gamma_n = 2 * zeta * std::sqrt(c.k * c.m_eff);
    c.steps *= 2;
    const State e = test::run_cpu(c.s, c.steps);
    ASSERT_EQ(e.grains.n_contacts[0], 0u);
    const Real ratio = test::kinetic_energy(e) / test::kinetic_energy(c.s);
    EXPECT_LT(ratio, previous) << "zeta " << zeta;
    EXPECT_GT(ratio, 0.0) << "zeta " << zeta;
    previous = ratio;
    // Momentum is still conserved.
    EXPECT_LT(norm(test::linear_momentum(e) - test::linear_momentum(c.s)), test::roundoff(1e-15));
  }
  EXPECT_LT(previous, 0.5);
}

// CabanaMD-style: integrate through a collision, flip the velocities, integrate back.
TEST(Collision, HeadOnIsTimeReversible) {
  const Collision c = make_collision(0, 3e-4, 0, 50);
  auto b = make_backend("cpu");
  b->upload(c.s);
  b->advance(c.steps);
  State s = c.s;
  b->download(s);
  ASSERT_GT(std::abs(s.grains.x[0] - c.s.grains.x[0]), 1e-4);  // it moved, and bounced
  for (auto* v : {&s.grains.vx, &s.grains.vy, &s.grains.vz, &s.grains.wx, &s.grains.wy, &s.grains.wz})
    for (Real& x : *v) x = -x;
  auto back = make_backend("cpu");
  back->upload(s);  // step > 0: the stored forces are those at the current positions
  back->advance(c.steps);
  back->download(s);
  for (int i = 0; i < 2; ++i) {
    const Real tol = test::roundoff(1e-10) * c.s.grains.radius[i];
    EXPECT_NEAR(s.grains.x[i], c.s.grains.x[i], tol);
    EXPECT_NEAR(s.grains.y[i], c.s.grains.y[i], tol);
    EXPECT_NEAR(s.grains.z[i], c.s.grains.z[i], tol);
    EXPECT_NEAR(s.grains.vx[i], -c.s.grains.vx[i], test::roundoff(1e-10) * std::abs(c.s.grains.vx[i]));
  }
}

}  // namespace
}  // namespace tillsim
