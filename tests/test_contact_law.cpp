// Unit tests of the contact law (seed eqs. 1, 2, 4): normal spring, tangential spring with Coulomb
// cap and history, history rotation, torque, and the exact antisymmetry of a pair.
#include <gtest/gtest.h>

#include <random>

#include "test_support.h"
#include "tillsim/physics/cell_grid.h"
#include "tillsim/physics/contact_law.h"

namespace tillsim {
namespace {

Material material(Real E, Real mu, Real gamma_n = 0) {
  Material m;
  m.E = E;
  m.mu = mu;
  m.gamma_n = gamma_n;
  return m;
}

void expect_vec_near(Vec3 a, Vec3 b, Real tol) {
  EXPECT_NEAR(a.x, b.x, tol);
  EXPECT_NEAR(a.y, b.y, tol);
  EXPECT_NEAR(a.z, b.z, tol);
}

void expect_vec_eq(Vec3 a, Vec3 b) {
  EXPECT_EQ(a.x, b.x);
  EXPECT_EQ(a.y, b.y);
  EXPECT_EQ(a.z, b.z);
}

TEST(ContactLaw, StiffnessIsEq1) {
  const Real E = 7e8, ri = 0.011, rj = 0.009;
  EXPECT_DOUBLE_EQ(contact_stiffness(E, ri, rj), E * kPi * (ri + rj) / 2);
  EXPECT_DOUBLE_EQ(contact_stiffness(E, ri, ri), E * kPi * ri);  // wall contact
}

TEST(ContactLaw, NormalForceValue) {
  const Material mat = material(7e8, 0.5);
  const Real ri = 0.01, rj = 0.012, delta = 1e-5;
  const Real k = contact_stiffness(mat.E, ri, rj);
  const Vec3 n{0.6, 0.0, 0.8};
  const ContactOutcome o = contact_law(n, delta, k, ri - delta / 2, {0, 0, 0}, {0, 0, 0}, mat, 1e-6);
  const Real fn = mat.E * kPi * (ri + rj) / 2 * delta;
  expect_vec_near(o.force, fn * n, test::roundoff(1e-12) * fn);
  expect_vec_near(o.torque, {0, 0, 0}, 0);
  expect_vec_near(o.delta_t, {0, 0, 0}, 0);
}

TEST(ContactLaw, NormalDampingNeverAttracts) {
  const Material mat = material(1e6, 0.5, 2.0);
  const Real k = contact_stiffness(mat.E, 0.01, 0.01), delta = 1e-4;
  const Vec3 n{0, 0, 1};
  // Approaching (v_n < 0): the viscous term adds to the spring.
  ContactOutcome o = contact_law(n, delta, k, 0.01, {0, 0, -0.3}, {0, 0, 0}, mat, 1e-6);
  EXPECT_NEAR(o.force.z, k * delta + 2.0 * 0.3, test::roundoff(1e-12) * k * delta);
  // Separating fast: the sum would be negative, the force is clamped to zero.
  o = contact_law(n, delta, k, 0.01, {0, 0, 1e3}, {0, 0, 0}, mat, 1e-6);
  EXPECT_EQ(o.force.z, 0.0);
}

TEST(ContactLaw, TangentialSpringBelowCap) {
  const Material mat = material(1e6, 0.5);
  const Real ri = 0.01, rj = 0.01, delta = 1e-4, dt = 1e-5;
  const Real k = contact_stiffness(mat.E, ri, rj);
  const Vec3 n{0, 0, 1};
  const Vec3 d_old{2e-6, -1e-6, 0};
  const Vec3 vc{0.1, 0.2, -0.05};  // the normal part does not enter the history
  const ContactOutcome o = contact_law(n, delta, k, ri - delta / 2, vc, d_old, mat, dt);
  const Vec3 d_new = test::v3(2e-6 + 0.1 * dt, -1e-6 + 0.2 * dt, 0);
  expect_vec_near(o.delta_t, d_new, test::roundoff(1e-18));
  ASSERT_LT(k * norm(d_new), mat.mu * k * delta);  // really below the cap
  expect_vec_near(o.force, k * delta * n - k * d_new, test::roundoff(1e-12) * k * delta);
}

TEST(ContactLaw, SlipThreshold) {
  const Material mat = material(1e6, 0.3);
  const Real ri = 0.01, rj = 0.008, delta = 2e-4, dt = 1e-5;
  const Real k = contact_stiffness(mat.E, ri, rj);
  const Real fn = k * delta;
  const Real cap = mat.mu * fn;
  const Vec3 n{0, 1, 0};
  const Vec3 t_dir{0.6, 0, 0.8};
  // Just below the cap: plain spring.
  {
    const Vec3 d_old = (0.999 * cap / k) * t_dir;
    const ContactOutcome o = contact_law(n, delta, k, ri - delta / 2, {0, 0, 0}, d_old, mat, dt);
    expect_vec_near(o.delta_t, d_old, test::roundoff(1e-18));
    EXPECT_NEAR(norm(o.force - fn * n), 0.999 * cap, test::roundoff(1e-12) * cap);
  }
  // Beyond: force on the cap, spring reset to mu f_n / k, direction kept.
  Vec3 d = (0.99 * cap / k) * t_dir;
  const Vec3 vc = 0.5 * t_dir;  // slipping steadily along t
  for (int step = 0; step < 20; ++step) {
    const ContactOutcome o = contact_law(n, delta, k, ri - delta / 2, vc, d, mat, dt);
    const Vec3 ft = o.force - fn * n;
    EXPECT_NEAR(dot(o.force, n), fn, test::roundoff(1e-12) * fn);
    EXPECT_NEAR(norm(ft), cap, test::roundoff(1e-12) * cap) << "step " << step;
    EXPECT_NEAR(norm(o.delta_t), cap / k, test::roundoff(1e-12) * cap / k) << "step " << step;
    expect_vec_near((1 / norm(ft)) * ft, -1.0 * t_dir, test::roundoff(1e-12));
    expect_vec_near((1 / norm(o.delta_t)) * o.delta_t, t_dir, test::roundoff(1e-12));
    d = o.delta_t;
  }
  // Reversing the slip direction unloads the spring: below the cap again.
  const ContactOutcome back = contact_law(n, delta, k, ri - delta / 2, -0.05 * t_dir, d, mat, dt);
  EXPECT_LT(norm(back.force - fn * n), cap);
}

TEST(ContactLaw, HistoryRotationKeepsLengthRemovesNormal) {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> g;
  for (int trial = 0; trial < 100; ++trial) {
    Vec3 n = test::v3(g(rng), g(rng), g(rng));
    n = (1 / norm(n)) * n;
    const Vec3 d_old = test::v3(1e-5 * g(rng), 1e-5 * g(rng), 1e-5 * g(rng));
    const Vec3 r = rotate_history(d_old, n);
    EXPECT_NEAR(norm(r), norm(d_old), test::roundoff(1e-14) * norm(d_old));
    EXPECT_NEAR(dot(r, n), 0.0, test::roundoff(1e-14) * norm(d_old));
    // r lies in the plane of d_old and n, on d_old's side.
    EXPECT_NEAR(dot(cross(d_old, n), r), 0.0, test::roundoff(1e-14) * norm(d_old) * norm(d_old));
    EXPECT_GT(dot(r, d_old), 0.0);
  }
  // Purely normal history has no tangential direction left: it vanishes.
  expect_vec_near(rotate_history({0, 0, 3e-6}, {0, 0, 1}), {0, 0, 0}, 0);
  // The law uses the rotated history.
  const Material mat = material(1e6, 0.5);
  const Vec3 n{0, 0, 1};
  const Vec3 d_old{3e-7, 0, 4e-7};
  const ContactOutcome o =
      contact_law(n, 1e-4, contact_stiffness(mat.E, 0.01, 0.01), 0.01, {0, 0, 0}, d_old, mat, 1e-5);
  expect_vec_near(o.delta_t, {5e-7, 0, 0}, test::roundoff(1e-20));
}

TEST(ContactLaw, TorqueIsLeverCrossTangentialForce) {
  const Material mat = material(1e6, 0.5);
  const Real ri = 0.01, rj = 0.015, delta = 1e-4, dt = 1e-5;
  const Real k = contact_stiffness(mat.E, ri, rj);
  const Vec3 n{0, 0, 1};
  const Vec3 d_old{1e-6, 2e-6, 0};
  const Real lever = ri - delta / 2;
  const ContactOutcome o = contact_law(n, delta, k, lever, {0, 0, 0}, d_old, mat, dt);
  const Vec3 ft = -k * d_old;
  // Contact point at -lever n from i's centre; tau = (-lever n) x f_t.
  const Vec3 expected{lever * ft.y, -lever * ft.x, 0};
  expect_vec_near(o.torque, expected, test::roundoff(1e-12) * lever * norm(ft));
  // The normal force makes no torque, even when large.
  const ContactOutcome pure = contact_law(n, 10 * delta, k, lever, {0, 0, 0}, {0, 0, 0}, mat, dt);
  expect_vec_near(pure.torque, {0, 0, 0}, 0);
}

// The pair as gather_contacts evaluates it from grain a's side.
struct Side {
  Vec3 x, v, w;
  Real r;
};
ContactOutcome pair_from(const Side& a, const Side& b, Vec3 d_old, const CellGrid& grid, const Material& mat, Real dt) {
  const Vec3 d = min_image(a.x - b.x, grid);
  const Real dist = sqrt(dot(d, d));
  const Vec3 n = (Real(1) / dist) * d;
  const Real delta = a.r + b.r - dist;
  const Vec3 vc = a.v - b.v - cross(a.r * a.w + b.r * b.w, n);
  return contact_law(n, delta, contact_stiffness(mat.E, a.r, b.r), a.r - Real(0.5) * delta, vc, d_old, mat, dt);
}

TEST(ContactLaw, PairIsExactlyAntisymmetricAcrossPeriodicFaces) {
  CellGrid grid;
  grid.origin = {0, 0, 0};
  grid.length = {0.1, 0.08, 0.2};
  grid.periodic_x = 1;
  grid.periodic_y = 1;
  std::mt19937_64 rng(42);
  std::uniform_real_distribution<double> u(-1, 1);
  int slipped = 0, periodic = 0;
  for (int trial = 0; trial < 2000; ++trial) {
    const Material mat = material(1e6, 0.1 + 0.4 * std::abs(u(rng)), trial % 2 ? 0.5 : 0.0);
    Side a, b;
    a.r = 0.01 * (1 + 0.1 * u(rng));
    b.r = 0.01 * (1 + 0.1 * u(rng));
    // a near a corner of the periodic box, b overlapping it from across the face (or not).
    const double uy = u(rng), ux = u(rng);  // a fixed order (see test::v3_draw)
    a.x = test::v3(0.005 * std::abs(ux), grid.length.y - 0.005 * std::abs(uy), 0.1);
    auto draw = [&] { return u(rng); };
    Vec3 off = test::v3_draw(draw);
    off = Real((a.r + b.r) * (1 - 0.01 * std::abs(u(rng))) / norm(off)) * off;
    b.x = {wrap_coord(a.x.x - off.x, 0, grid.length.x, 1), wrap_coord(a.x.y - off.y, 0, grid.length.y, 1),
           a.x.z - off.z};
    if (std::abs(a.x.x - b.x.x) > grid.length.x / 2 || std::abs(a.x.y - b.x.y) > grid.length.y / 2) ++periodic;
    auto draw100 = [&] { return 100 * u(rng); };
    auto draw_um = [&] { return 1e-6 * u(rng); };
    a.v = test::v3_draw(draw);
    b.v = test::v3_draw(draw);
    a.w = test::v3_draw(draw100);
    b.w = test::v3_draw(draw100);
    const Vec3 d_old = test::v3_draw(draw_um);
    const Real dt = 1e-5;
    const ContactOutcome ij = pair_from(a, b, d_old, grid, mat, dt);
    const ContactOutcome ji = pair_from(b, a, -d_old, grid, mat, dt);
    expect_vec_eq(ji.force, -ij.force);
    expect_vec_eq(ji.delta_t, -ij.delta_t);
    const Real fn = dot(ij.force, min_image(a.x - b.x, grid)) / norm(min_image(a.x - b.x, grid));
    if (norm(ij.delta_t) * contact_stiffness(mat.E, a.r, b.r) >= mat.mu * fn * (1 - 1e-9)) ++slipped;
  }
  EXPECT_GT(periodic, 500);  // most pairs straddle a periodic face
  EXPECT_GT(slipped, 100);   // both branches of the law are exercised
  EXPECT_LT(slipped, 1900);
}

}  // namespace
}  // namespace tillsim
