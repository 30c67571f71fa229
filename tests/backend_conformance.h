// Shared test bodies run once per backend (OpenMM style): each takes a backend spec
// (backend_spec.h: "cpu", "cuda" or "cuda:GATHER") and checks a property every backend must have.
// test_backend_conformance.cpp instantiates them for "cpu" and the CUDA gathers; the CPU suites
// call some of them directly.
#pragma once
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <string>
#include <vector>

#if __has_include("tillsim/format.h")
#include "tillsim/format.h"
#define TILLSIM_TEST_HAVE_FORMAT 1
#endif

#include "backend_spec.h"
#include "state_compare.h"
#include "test_support.h"
#include "tillsim/error.h"

namespace tillsim::conformance {

using test::add_grain;

// The backend, or nullptr when it cannot be made here (not compiled in, no device).
inline std::unique_ptr<Backend> try_backend(const std::string& name, std::string* why = nullptr) {
  try {
    return test::make_backend_of(name);
  } catch (const std::exception& e) {
    if (why) *why = e.what();
    return nullptr;
  }
}

// Every run part of two states, bit for bit (state_compare.h).
using test::expect_states_equal;

// One grain on the bottom plane, damped, settles: the wall's normal force equals m g.
inline void resting_grain(const std::string& backend) {
  State s = test::empty_state({0, 0, 0}, {0.1, 0.1, 0.1}, true);
  const Real r = 0.01;
  s.params.material.E = 7e8;
  s.params.material.mu = 0.5;
  s.params.gravity = {0, 0, -9.81};
  s.params.bottom_wall = 1;
  test::add_grain(s, {0.05, 0.05, r}, r);  // touching the plane, at rest
  const Real m = test::mass_of(s, 0);
  const Real k = contact_stiffness(s.params.material.E, r, r);
  s.params.material.gamma_n = std::sqrt(k * m);  // damping ratio 1/2
  s.params.dt = Real(0.07) * test::time_scale(s);
  auto b = test::make_backend_of(backend);
  const State e = test::run(*b, s, 3000);
  const Real mg = m * 9.81;
  EXPECT_NEAR(e.grains.fz[0], mg, 1e-6 * mg);
  EXPECT_NEAR(e.grains.fx[0], 0, test::roundoff(1e-12) * mg);
  EXPECT_NEAR(e.grains.fy[0], 0, test::roundoff(1e-12) * mg);
  const Real z_ulp = std::numeric_limits<Real>::epsilon() * r;  // resolution of z itself
  EXPECT_NEAR(e.grains.z[0], r - mg / k, 1e-6 * mg / k + 4 * z_ulp);
  EXPECT_NEAR(e.grains.vz[0], 0, 1e-6 * std::sqrt(m / k) * 9.81 + 4 * z_ulp / s.params.dt);
  ASSERT_EQ(e.grains.n_contacts[0], 1u);
  ASSERT_EQ(e.history.partner.size(), 1u);
  EXPECT_EQ(e.history.partner[0], kWallPartnerBase + uint32_t(kWallBottom));
  EXPECT_EQ(e.grains.x[0], Real(0.05));  // nothing pushed it sideways
  EXPECT_EQ(e.grains.y[0], Real(0.05));
}

// Same input twice on fresh backends: identical bits.
inline void deterministic(const std::string& backend) {
  const State s = test::settling_packing(11);
  auto b1 = test::make_backend_of(backend);
  auto b2 = test::make_backend_of(backend);
  const State e1 = test::run(*b1, s, 300);
  const State e2 = test::run(*b2, s, 300);
  expect_states_equal(e1, e2);
  // The same backend object, uploaded again, too.
  const State e3 = test::run(*b1, s, 300);
  expect_states_equal(e1, e3);
}

// 2N steps == N steps, download, fresh backend, upload, N steps: bit for bit, through the State
// and (when the format exists) through a file. Returns the state at 2N for further checks.
inline State restart_equals_uninterrupted(const std::string& backend, int64_t n = 200) {
  const State s = test::settling_packing(5);
  auto full = test::make_backend_of(backend);
  const State ref = test::run(*full, s, 2 * n);

  auto first = test::make_backend_of(backend);
  State mid = test::run(*first, s, n);
  EXPECT_EQ(mid.time.step, n);
  first.reset();
  auto second = test::make_backend_of(backend);
  const State restarted = test::run(*second, mid, n);
  {
    SCOPED_TRACE("restart through the State");
    expect_states_equal(ref, restarted);
  }
#if defined(TILLSIM_TEST_HAVE_FORMAT)
  {
    SCOPED_TRACE("restart through a file");
    const std::string path = ::testing::TempDir() + "tillsim_restart_" + backend + ".bin";
    write_state(mid, path);
    const State from_file = read_state(path);
    std::remove(path.c_str());
    auto third = test::make_backend_of(backend);
    expect_states_equal(ref, test::run(*third, from_file, n));
  }
#endif
  return ref;
}

// The history table's layout (columns moved by re-sorts, compacted every kHistoryCompactSteps
// steps) never changes results: an uninterrupted run through several compactions equals the same
// run in chunks of an odd length, each chunk uploaded from the download of the one before (an
// upload starts from the identity layout).
inline void history_layout_invisible(const std::string& backend) {
  const State s = test::settling_packing(9);
  const int64_t chunk = 700, chunks = 4;  // 2800 steps: 2 compactions uninterrupted, none in a chunk
  auto full = test::make_backend_of(backend);
  const State ref = test::run(*full, s, chunk * chunks);
  State cur = s;
  for (int64_t k = 0; k < chunks; ++k) {
    auto b = test::make_backend_of(backend);
    cur = test::run(*b, cur, chunk);
  }
  expect_states_equal(ref, cur);
  uint64_t rows = 0;
  for (uint32_t p : ref.history.partner) rows += is_wall_partner(p) ? 0 : 1;
  EXPECT_GT(rows, ref.grains.size()) << "the packing has settled into contact: the history is in use";
}

// Independent minimum image (branches, not round()).
inline Real brute_image(Real d, Real L, int periodic) {
  if (!periodic) return d;
  while (d > L / 2) d -= L;
  while (d < -L / 2) d += L;
  return d;
}

// All partners of every grain (grain ids and wall codes), by brute force.
inline std::vector<std::vector<uint32_t>> brute_contacts(const State& s) {
  const GrainArrays& g = s.grains;
  const Domain& d = s.params.domain;
  const size_t n = g.size();
  std::vector<std::vector<uint32_t>> out(n);
  for (size_t i = 0; i < n; ++i) {
    for (size_t j = 0; j < n; ++j) {
      if (i == j) continue;
      const Real dx = brute_image(g.x[i] - g.x[j], d.length.x, d.periodic_x);
      const Real dy = brute_image(g.y[i] - g.y[j], d.length.y, d.periodic_y);
      const Real dz = g.z[i] - g.z[j];
      const Real rs = g.radius[i] + g.radius[j];
      if (dx * dx + dy * dy + dz * dz < rs * rs) out[i].push_back(uint32_t(j));
    }
    const Real r = g.radius[i];
    auto wall = [&](bool touching, int w) {
      if (touching) out[i].push_back(kWallPartnerBase + uint32_t(w));
    };
    wall(s.params.bottom_wall && g.z[i] - d.origin.z < r, kWallBottom);
    wall(s.params.top.mode != int32_t(TopWallMode::kNone) && s.params.top.z - g.z[i] < r, kWallTop);
    wall(!d.periodic_x && g.x[i] - d.origin.x < r, kWallXMin);
    wall(!d.periodic_x && d.origin.x + d.length.x - g.x[i] < r, kWallXMax);
    wall(!d.periodic_y && g.y[i] - d.origin.y < r, kWallYMin);
    wall(!d.periodic_y && d.origin.y + d.length.y - g.y[i] < r, kWallYMax);
    std::sort(out[i].begin(), out[i].end());
  }
  return out;
}

// Random polydisperse grains in the box, a quarter of them straddling a periodic face or corner.
inline State random_packing(uint64_t seed, int n, bool px, bool py) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  const Real r0 = 0.01;
  State s = test::empty_state({-0.05, 0.02, -0.01}, {0.2, 0.16, 0.1}, true);
  s.params.domain.periodic_x = px;
  s.params.domain.periodic_y = py;
  s.params.material.E = 1e5;
  s.params.bottom_wall = 1;
  s.params.top.mode = int32_t(TopWallMode::kFixed);
  s.params.top.z = s.params.domain.origin.z + s.params.domain.length.z;
  s.params.max_contacts = 64;
  const Vec3 o = s.params.domain.origin, L = s.params.domain.length;
  for (int k = 0; k < n; ++k) {
    const Real r = r0 * Real(0.7 + 0.6 * u(rng));
    const double uz = u(rng), uy = u(rng), ux = u(rng);  // a fixed order (GCC's argument order)
    Vec3 x = test::v3(o.x + L.x * ux, o.y + L.y * uy, o.z + r * Real(0.9) + (L.z - Real(1.8) * r) * uz);
    const int near_face = int(u(rng) * 8);
    if (near_face == 0) x.x = o.x + r * Real(u(rng));
    if (near_face == 1) x.x = o.x + L.x - r * Real(u(rng));
    if (near_face == 2) x.y = o.y + r * Real(u(rng));
    if (near_face == 3) x.y = o.y + L.y - r * Real(u(rng)) * Real(0.999);
    add_grain(s, x, r);
  }
  // Two grains at opposite corners, touching only through both periodic faces.
  add_grain(s, {o.x + Real(0.002), o.y + Real(0.002), o.z + L.z / 2}, r0);
  add_grain(s, {o.x + L.x - Real(0.002), o.y + L.y - Real(0.002), o.z + L.z / 2}, r0);
  s.params.dt = Real(0.07) * test::time_scale(s);
  return s;
}

inline void expect_contacts_match(const State& s, const std::string& what) {
  const auto brute = brute_contacts(s);
  const ContactHistory& h = s.history;
  ASSERT_EQ(h.offset.size(), s.grains.size() + 1);
  size_t total = 0, periodic_pairs = 0;
  for (size_t i = 0; i < s.grains.size(); ++i) {
    std::vector<uint32_t> found(h.partner.begin() + long(h.offset[i]), h.partner.begin() + long(h.offset[i + 1]));
    std::sort(found.begin(), found.end());
    EXPECT_EQ(found, brute[i]) << what << ": grain " << i;
    EXPECT_EQ(s.grains.n_contacts[i], brute[i].size()) << what << ": grain " << i;
    total += brute[i].size();
    for (uint32_t j : brute[i])
      if (j < s.grains.size() && std::abs(s.grains.x[i] - s.grains.x[j]) + std::abs(s.grains.y[i] - s.grains.y[j]) >
                                     s.params.domain.length.y / 2)
        ++periodic_pairs;
  }
  EXPECT_GT(total, s.grains.size()) << what;  // a real test: many contacts
  if (s.params.domain.periodic_x && s.params.domain.periodic_y) {
    EXPECT_GT(periodic_pairs, 10u) << what;
  }
}

// delta_t(i, j) == -delta_t(j, i), bit for bit.
inline void expect_history_antisymmetric(const State& s) {
  const ContactHistory& h = s.history;
  auto find = [&](uint32_t i, uint32_t j) -> long {
    for (uint64_t k = h.offset[i]; k < h.offset[i + 1]; ++k)
      if (h.partner[k] == j) return long(k);
    return -1;
  };
  size_t nonzero = 0;
  for (uint32_t i = 0; i < s.grains.size(); ++i)
    for (uint64_t k = h.offset[i]; k < h.offset[i + 1]; ++k) {
      const uint32_t j = h.partner[k];
      if (is_wall_partner(j)) continue;
      const long kk = find(j, i);
      ASSERT_GE(kk, 0) << "contact " << i << "-" << j << " missing on " << j << "'s side";
      EXPECT_EQ(h.dx[k], -h.dx[size_t(kk)]);
      EXPECT_EQ(h.dy[k], -h.dy[size_t(kk)]);
      EXPECT_EQ(h.dz[k], -h.dz[size_t(kk)]);
      if (h.dx[k] != 0) ++nonzero;
    }
  EXPECT_GT(nonzero, 0u);
}

// The cell list finds exactly the contacts of an O(N^2) minimum-image search, at upload and after
// grains moved (some across the periodic faces).
inline void contacts_match_brute_force(const std::string& backend, uint64_t seed) {
  const bool px = seed % 3 != 1, py = seed % 3 != 2;  // both periodic, or one axis bounded by walls
  const State s0 = random_packing(seed, 300, px, py);
  auto b = test::make_backend_of(backend);
  b->upload(s0);
  State s = s0;
  b->download(s);
  expect_contacts_match(s, "at upload");
  for (size_t k = 0; k < s.history.partner.size(); ++k) {
    EXPECT_EQ(s.history.dx[k], 0.0);  // new contacts start with no tangential displacement
    EXPECT_EQ(s.history.dy[k], 0.0);
    EXPECT_EQ(s.history.dz[k], 0.0);
  }
  // Grains move, some across the periodic faces; contacts are those of the downloaded positions.
  b->advance(20);
  b->download(s);
  for (size_t i = 0; i < s.grains.size(); ++i) {
    const Domain& d = s.params.domain;
    if (d.periodic_x) {
      EXPECT_TRUE(s.grains.x[i] >= d.origin.x && s.grains.x[i] < d.origin.x + d.length.x);
    }
    if (d.periodic_y) {
      EXPECT_TRUE(s.grains.y[i] >= d.origin.y && s.grains.y[i] < d.origin.y + d.length.y);
    }
  }
  expect_contacts_match(s, "after 20 steps");
  expect_history_antisymmetric(s);
}

// A small damped packing in a periodic box on the bottom plane: nx x ny x nz grains.
inline State small_packing(uint64_t seed, int nx, int ny, int nz) {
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
      for (int i = 0; i < nx; ++i) {
        // Draws in a fixed order (radius, z, y, x: the order GCC evaluated the arguments in when
        // the suites were verified); function arguments are evaluated in an unspecified order,
        // and clang's differs.
        const double ur = u(rng), uz = u(rng), uy = u(rng), ux = u(rng);
        add_grain(s,
                  test::v3((i + 0.5 + 0.1 * ux) * spacing, (j + 0.5 + 0.1 * uy) * spacing,
                           r0 + k * spacing + 0.1 * r0 * std::abs(uz)),
                  r0 * (1 + 0.02 * ur));
      }
  const Real k = contact_stiffness(s.params.material.E, r0, r0);
  const Real m = grain_mass(r0, s.params.material.rho_s);
  s.params.material.gamma_n = 0.5 * std::sqrt(k * m);
  s.params.dt = 0.07 * test::time_scale(s);
  return s;
}

inline Real top_of(const State& s) {
  Real z = 0;
  for (size_t i = 0; i < s.grains.size(); ++i) z = std::max(z, s.grains.z[i] + s.grains.radius[i]);
  return z;
}

// The v_x(y) table driven_and_fixed() sets, evaluated independently of the engine.
inline Real expected_profile(Real y) {
  const Real y0 = 0.02, y1 = 0.04, y2 = 0.06, v0 = 0.0, v1 = 0.01, v2 = 0.05;
  if (y <= y0) return v0;
  if (y <= y1) return v0 + (v1 - v0) * (y - y0) / (y1 - y0);
  if (y <= y2) return v1 + (v2 - v1) * (y - y1) / (y2 - y1);
  return v2;
}

// A stress-controlled top wall on a damped packing settles where the grains carry sigma0 Lx Ly.
inline void stress_wall_settles(const std::string& backend) {
  State s = small_packing(1, 4, 4, 3);
  const Real area = s.params.domain.length.x * s.params.domain.length.y;
  const Real m = grain_mass(0.01, s.params.material.rho_s);
  s.params.top.mode = int32_t(TopWallMode::kStress);
  s.params.top.z = top_of(s) + 0.002;
  s.params.top.mass = 4 * m;
  // About ten times the packing's weight: the load, not gravity, sets the contact forces.
  s.params.top.sigma0 = 10 * m * 9.81 * s.grains.size() / area;
  auto b = test::make_backend_of(backend);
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

// The Young's modulus of the grain under the top wall (at height z): its weight presses it m g / k
// into the wall, with E = 7e8 5e-9 m, ~1.3 single-precision spacings of a 4 cm height, too few for
// N = m g. Where Real cannot resolve it, the grain is soft enough for the overlap to span
// kOverlapSpacings spacings (a double build keeps E = 7e8).
constexpr double kOverlapSpacings = 4096;
inline Real top_wall_grain_E(Real r, Real rho, Real g, Real z) {
  const double spacing = double(z) * double(std::numeric_limits<Real>::epsilon());
  const double E_resolved = double(grain_mass(r, rho) * g) / (kOverlapSpacings * spacing * double(kPi) * double(r));
  return Real(std::min(7e8, E_resolved));
}

// A double sum of n terms (each addition rounded to the nearest double) is within n half-spacings
// of the exact value (positive, the largest reached).
inline void expect_within_half_spacings(double sum, double exact, int64_t n) {
  const double half_spacing = 0.5 * (std::nextafter(exact, 2 * exact) - exact);
  EXPECT_NEAR(sum, exact, double(n) * half_spacing);
}

// The clock is a double in every build: after n steps from t0 it is the double sum t += dt, step
// by step (bit for bit), within n half-spacings of t0 + n dt (each addition rounds to the nearest
// double, by at most half a spacing of the largest time reached). The step here is 8.4 spacings
// of float at 1 s: a float clock would take every step as 8 spacings, 4.6 % short. The phase of
// the oscillating wall stress follows the same double clock: a free stress-controlled wall's
// velocity is the integral of -sigma(t) A / m_w over [t0, t0 + n dt].
inline void clock_keeps_time(const std::string& backend) {
  State s = small_packing(2, 4, 4, 1);  // (3 contact cells along x and y for the Verlet list too)
  const double area = double(s.params.domain.length.x) * double(s.params.domain.length.y);
  s.params.top.mode = int32_t(TopWallMode::kStress);
  s.params.top.z = s.params.domain.length.z;  // no grain in reach
  s.params.top.mass = 2;
  s.params.top.sigma0 = 1;
  s.params.top.sigma_amp = 0.5;
  s.params.top.sigma_freq = 250;  // a quarter period: the 46 us a float clock loses is 0.073 rad
  s.time.t = 1.0;
  s.time.t_end = 2.0;
  s.params.dt = Real(1e-6);
  const int64_t n = 1000;
  auto b = test::make_backend_of(backend);
  const State e = test::run(*b, s, n);
  const BackendStatus st = b->status();

  double t = s.time.t;
  for (int64_t k = 0; k < n; ++k) t += double(s.params.dt);
  EXPECT_EQ(e.time.t, t);
  EXPECT_EQ(st.t, t);
  const double exact = s.time.t + double(n) * double(s.params.dt);
  expect_within_half_spacings(e.time.t, exact, n);

  // The half kicks at both ends of each step are the trapezoidal rule, (w dt)^2 / 12 = 2e-7
  // relative; the wall's velocity sums 2n half kicks in Real (2n 2^-24 = 1.2e-4 in float). A
  // float clock's phase makes it 1.8 % off.
  const double t0 = s.time.t, w = 2 * 3.14159265358979323846 * double(s.params.top.sigma_freq);
  const double impulse = double(s.params.top.sigma0) * (exact - t0) +
                         double(s.params.top.sigma_amp) * (std::cos(w * t0) - std::cos(w * exact)) / w;
  const double vz = -impulse * area / double(s.params.top.mass);
  EXPECT_NEAR(double(e.params.top.vz), vz, 1e-3 * std::abs(vz));
}

// The top wall's position is a double in every build, like the clock: a wall at a prescribed
// velocity is after n steps at the double sum z += dt v, step by step (bit for bit), within n
// half-spacings of z0 + n dt v. Here dt v = 1e-9 m is an eighth of the float spacing at the wall
// (7.5e-9 m at 0.08 m): a float position would not move at all.
inline void prescribed_wall_keeps_pace(const std::string& backend) {
  State s = small_packing(2, 4, 4, 1);  // (3 contact cells along x and y for the Verlet list too)
  s.params.top.mode = int32_t(TopWallMode::kVelocity);
  s.params.top.velocity = Real(-1e-3);
  s.params.top.z = s.params.domain.length.z;  // 6 cm above the grains
  s.params.dt = Real(1e-6);
  const int64_t n = 1000;
  auto b = test::make_backend_of(backend);
  const State e = test::run(*b, s, n);
  const BackendStatus st = b->status();

  double z = s.params.top.z;
  for (int64_t k = 0; k < n; ++k) z += double(s.params.dt) * double(s.params.top.velocity);
  EXPECT_EQ(e.params.top.z, z);
  EXPECT_EQ(st.top.z, z);
  const double exact = s.params.top.z + double(n) * double(s.params.dt) * double(s.params.top.velocity);
  expect_within_half_spacings(e.params.top.z, exact, n);
  EXPECT_EQ(st.top.force, 0);  // (no grain reached)
}

// One grain pressed against a fixed top wall by gravity pointing up (+z), sliding along x at v0,
// not spinning, at its equilibrium overlap (normal force N = m g from the first step). own_mu < 0
// leaves the wall with the grains' friction (no walls/top/mu), else gives it wall_mu.
inline State grain_under_top_wall(Real v0, Real grain_mu, int own_mu, Real wall_mu) {
  State s = test::empty_state({0, 0, 0}, {0.1, 0.1, 0.1}, true);
  const Real r = 0.01, g = 9.81;
  s.params.material.E = top_wall_grain_E(r, s.params.material.rho_s, g, Real(0.05));
  s.params.material.mu = grain_mu;
  s.params.gravity = {0, 0, g};
  s.params.top.mode = int32_t(TopWallMode::kFixed);
  s.params.top.z = Real(0.05);
  s.params.top.own_mu = own_mu;
  s.params.top.mu = wall_mu;
  const Real m = grain_mass(r, s.params.material.rho_s);
  const Real delta = m * g / contact_stiffness(s.params.material.E, r, r);
  test::add_grain(s, {0.05, 0.05, Real(s.params.top.z) - r + delta}, r, {v0, 0, 0});
  s.params.dt = Real(0.07) * test::time_scale(s);
  return s;
}

// The top wall's own Coulomb coefficient (walls/top/mu): a grain sliding under a frictionless wall
// keeps v_x and does not spin (no tangential force at all); with a wall friction mu_w it slides at
// the deceleration mu_w g (tangential force mu_w N, N = m g) until rolling (v0 / (3.5 mu_w g));
// with mu_w equal to the grains' mu it gives the very bits of a wall without its own coefficient.
inline void top_wall_friction(const std::string& backend) {
  const Real v0 = 0.1, g = 9.81, mu = 0.4;
  // 3 ms, before the grain under the slowest wall (mu_w = 0.2) rolls (15 ms): 2000 steps at
  // E = 7e8, as many fewer as a softer grain's step is longer (dt ~ E^-1/2).
  const double E = double(grain_under_top_wall(v0, mu, 1, 0).params.material.E);
  const int64_t n = std::llround(2000 * std::sqrt(E / 7e8));
  auto run = [&](int own_mu, Real wall_mu) {
    auto b = test::make_backend_of(backend);
    return test::run(*b, grain_under_top_wall(v0, mu, own_mu, wall_mu), n);
  };
  const State frictionless = run(1, 0);
  EXPECT_EQ(frictionless.grains.vx[0], v0);
  EXPECT_EQ(frictionless.grains.fx[0], 0);
  EXPECT_EQ(frictionless.grains.wy[0], 0);
  ASSERT_EQ(frictionless.grains.n_contacts[0], 1u);  // in contact all along, pressed by m g
  EXPECT_EQ(frictionless.history.partner[0], kWallPartnerBase + uint32_t(kWallTop));
  const State s0 = grain_under_top_wall(v0, mu, 1, 0);
  const Real t = Real(n) * s0.params.dt, m = test::mass_of(s0, 0);
  // The grain's centre sits on the spacing of its height z = 0.04 m (at most z eps): within half
  // of it of the balance, the force within k z eps / 2 of m g (the double tolerance where larger).
  const double k = double(contact_stiffness(s0.params.material.E, Real(0.01), Real(0.01)));
  const double half_spacing_force = k * 0.04 * double(std::numeric_limits<Real>::epsilon()) / 2;
  EXPECT_NEAR(frictionless.grains.fz[0], -m * g, std::max(1e-9 * double(m * g), half_spacing_force));

  for (Real mu_w : {mu, Real(0.2)}) {
    const State e = run(1, mu_w);
    // The spring reaches the Coulomb cap within the first step: at most a step's worth of mu_w g.
    EXPECT_NEAR(e.grains.vx[0], v0 - mu_w * g * t, 2 * mu_w * g * s0.params.dt) << "mu_w " << mu_w;
    EXPECT_NEAR(e.grains.fx[0], -mu_w * m * g, std::max(1e-6 * double(mu_w * m * g), double(mu_w) * half_spacing_force))
        << "mu_w " << mu_w;
    EXPECT_LT(e.grains.wy[0], 0) << "the wall's friction spins the grain up (rolling along the wall)";
  }
  State implied = run(0, Real(0.9));  // (mu is not read without own_mu)
  EXPECT_EQ(implied.params.top.own_mu, 0);
  implied.params.top.own_mu = 1, implied.params.top.mu = mu;  // the rest of the run, bit for bit:
  test::expect_states_equal(implied, run(1, mu), "the grains' friction, implied or given");
}

// DRIVEN grains follow v_x(y) exactly with z free; FIXED grains do not move.
inline void driven_and_fixed(const std::string& backend) {
  State s = small_packing(5, 4, 4, 4);
  s.params.profile.n = 3;
  const Real py[] = {0.02, 0.04, 0.06}, pv[] = {0.0, 0.01, 0.05};
  for (int k = 0; k < 3; ++k) s.params.profile.y[k] = py[k], s.params.profile.vx[k] = pv[k];
  const size_t n = s.grains.size(), layer = 16;
  for (size_t i = 0; i < layer; ++i) s.grains.flags[i] = kFlagFixed;       // bottom layer
  for (size_t i = n - layer; i < n; ++i) s.grains.flags[i] = kFlagDriven;  // top layer
  s.grains.vx[0] = 1.0;  // a FIXED grain's initial velocity is overridden
  s.grains.wz[n - 1] = 5.0;
  s.params.top.mode = int32_t(TopWallMode::kStress);
  s.params.top.z = top_of(s) + 0.001;
  s.params.top.mass = 0.05;
  s.params.top.sigma0 = 100;
  const int64_t steps = 400;
  const State e = test::run(*test::make_backend_of(backend), s, steps);
  const Real t = e.time.t;
  size_t vertical = 0;
  for (size_t i = 0; i < layer; ++i) {
    EXPECT_EQ(e.grains.x[i], s.grains.x[i]);
    EXPECT_EQ(e.grains.y[i], s.grains.y[i]);
    EXPECT_EQ(e.grains.z[i], s.grains.z[i]);
    for (const auto* v : {&e.grains.vx, &e.grains.vy, &e.grains.vz, &e.grains.wx, &e.grains.wy, &e.grains.wz})
      EXPECT_EQ((*v)[i], 0.0) << "fixed grain " << i;
  }
  for (size_t i = n - layer; i < n; ++i) {
    const Real vx = expected_profile(s.grains.y[i]);
    EXPECT_NEAR(e.grains.vx[i], vx, test::roundoff(1e-15)) << "driven grain " << i;
    EXPECT_EQ(e.grains.vy[i], 0.0);
    EXPECT_EQ(e.grains.y[i], s.grains.y[i]);
    EXPECT_EQ(e.grains.wx[i], 0.0);
    EXPECT_EQ(e.grains.wy[i], 0.0);
    EXPECT_EQ(e.grains.wz[i], 0.0);
    const Real L = s.params.domain.length.x;
    Real dx = e.grains.x[i] - s.grains.x[i];
    if (dx < -L / 2) dx += L;  // crossed the periodic face
    EXPECT_NEAR(dx, vx * t, test::roundoff(1e-12)) << "driven grain " << i;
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
}

struct Collision {
  State s;
  Real k = 0, m_eff = 0, t_contact = 0;  // stiffness, reduced mass, contact duration
  int64_t steps = 0;                     // enough to finish the collision
};

// Grain 0 at the origin moving +x, grain 1 (smaller) coming from +x in the centre-of-mass frame.
// `b` is the impact parameter as a fraction of r0 + r1, `gap` the initial surface gap (m); with
// gap = 0 the contact starts exactly at t = 0, on the step grid. dt = t_contact / per_contact.
inline Collision make_collision(Real b, Real gap, Real mu, Real per_contact, Vec3 w0 = {0, 0, 0}) {
  Collision c;
  c.s = test::empty_state({-0.1, -0.1, -0.1}, {0.2, 0.2, 0.2}, false);
  State& s = c.s;
  s.params.material.E = 1e6;
  s.params.material.mu = mu;
  const Real r0 = 0.01, r1 = 0.008, v0 = 0.5;
  const Real m0 = grain_mass(r0, s.params.material.rho_s), m1 = grain_mass(r1, s.params.material.rho_s);
  c.k = contact_stiffness(s.params.material.E, r0, r1);
  c.m_eff = m0 * m1 / (m0 + m1);
  c.t_contact = kPi * std::sqrt(c.m_eff / c.k);
  const Real bb = b * (r0 + r1);
  const Real dx = std::sqrt((r0 + r1) * (r0 + r1) - bb * bb);
  add_grain(s, {0, 0, 0}, r0, {v0, 0, 0}, kFlagFree, w0);
  add_grain(s, {dx + gap, bb, 0}, r1, {-v0 * m0 / m1, 0, 0});
  s.params.dt = c.t_contact / per_contact;
  const Real v_rel = v0 * (1 + m0 / m1);
  c.steps = int64_t((Real(1.5) * c.t_contact + 2 * gap / v_rel) / s.params.dt) + 2;
  return c;
}

inline Real scale_of_angular_momentum(const State& s) {
  Real l = 0;
  for (size_t i = 0; i < s.grains.size(); ++i) {
    const Vec3 x{s.grains.x[i], s.grains.y[i], s.grains.z[i]}, v{s.grains.vx[i], s.grains.vy[i], s.grains.vz[i]};
    l += test::mass_of(s, i) * (norm(x) + s.grains.radius[i]) * norm(v);
  }
  return l;
}

// Oblique collisions with friction and spin: momentum and angular momentum to round-off.
inline void collision_conserves_momenta(const std::string& backend) {
  for (Real mu : {0.0, 0.1, 0.5}) {
    // Oblique, with grain 0 spinning: tangential forces, slip (mu 0.1) and sticking (mu 0.5).
    const Collision c = make_collision(0.6, 2e-4, mu, 60, {10, -20, 30});
    const Vec3 p0 = test::linear_momentum(c.s);
    const Vec3 l0 = test::angular_momentum(c.s);
    auto b = test::make_backend_of(backend);
    b->upload(c.s);
    State s = c.s;
    const Real p_scale = test::mass_of(s, 0) * 0.5 * 2;
    const Real l_scale = scale_of_angular_momentum(s);
    for (int64_t k = 0; k < c.steps; k += 5) {
      b->advance(5);
      b->download(s);
      const Vec3 p = test::linear_momentum(s), l = test::angular_momentum(s);
      EXPECT_LT(norm(p - p0), test::roundoff(1e-13) * p_scale) << "mu " << mu << " step " << k;
      EXPECT_LT(norm(l - l0), test::roundoff(1e-12) * l_scale) << "mu " << mu << " step " << k;
    }
    EXPECT_EQ(s.grains.n_contacts[0], 0u);
    // Friction changed the spins (so the angular-momentum test had something to balance).
    if (mu > 0) {
      EXPECT_GT(std::abs(s.grains.wz[1]), 1.0) << "mu " << mu;
    }
    // Friction never creates energy (beyond the integrator's O(dt^2)).
    EXPECT_LT(test::kinetic_energy(s), test::kinetic_energy(c.s) * (1 + 1e-3)) << "mu " << mu;
  }
}

}  // namespace tillsim::conformance
