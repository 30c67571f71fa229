// Small builders for in-memory test states, shared by the test suites (no file format involved).
#pragma once
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <system_error>
#include <string>
#include <unistd.h>
#include <limits>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "tillsim/backend.h"
#include "tillsim/physics/contact_law.h"
#include "tillsim/physics/integrator.h"
#include "tillsim/state.h"

namespace tillsim::test {

// A Vec3 from doubles, whatever Real is (no narrowing in a float build).
inline Vec3 v3(double x, double y, double z) { return {Real(x), Real(y), Real(z)}; }

// Three draws of f() into a Vec3 in a fixed order: z, then y, then x (the order GCC evaluated
// v3(f(), f(), f())'s arguments in when the suites were verified; argument evaluation order is
// unspecified and clang's differs, which gave clang builds other random packings).
template <class F>
inline Vec3 v3_draw(F&& f) {
  const double z = f();
  const double y = f();
  const double x = f();
  return v3(x, y, z);
}

// Round-off tolerances are written for double; a float build scales them by the ratio of epsilons.
constexpr double kRoundoffScale = double(std::numeric_limits<Real>::epsilon()) / std::numeric_limits<double>::epsilon();
inline double roundoff(double tol_in_double) { return tol_in_double * kRoundoffScale; }

// The directories scratch_dir made, removed when the test program exits normally unless a test
// failed (then they stay for a look). Without this every run of the suite leaves its outputs in
// the temp dir, and a later process with the same pid would find a stale series there.
struct ScratchDirs {
  std::vector<std::filesystem::path> paths;
  ~ScratchDirs() {
    if (::testing::UnitTest::GetInstance()->Failed()) return;
    std::error_code ec;  // (best effort: a directory already removed by its test is no error)
    for (const auto& p : paths) std::filesystem::remove_all(p, ec);
  }
};

// Directory d, emptied (a stale one of an earlier process is removed first) and removed at exit.
inline std::filesystem::path scratch_dir(const std::filesystem::path& d) {
  static ScratchDirs dirs;
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  dirs.paths.push_back(d);
  return d;
}

// An empty directory of its own under the system temp dir (tag and pid: parallel ctest safe),
// removed at exit.
inline std::filesystem::path fresh_dir(const std::string& tag) {
  return scratch_dir(std::filesystem::temp_directory_path() / ("tillsim_" + tag + "_" + std::to_string(::getpid())));
}

// A state with no grains: box [origin, origin + length), gravity off, no walls.
inline State empty_state(Vec3 origin, Vec3 length, bool periodic_xy) {
  State s;
  s.params.domain.origin = origin;
  s.params.domain.length = length;
  s.params.domain.periodic_x = periodic_xy ? 1 : 0;
  s.params.domain.periodic_y = periodic_xy ? 1 : 0;
  s.params.gravity = {0, 0, 0};
  s.params.bottom_wall = 0;
  s.params.top.mode = int32_t(TopWallMode::kNone);
  s.time.t = 0;
  s.time.step = 0;
  return s;
}

// Append one grain; returns its id.
inline uint32_t add_grain(State& s, Vec3 x, Real r, Vec3 v = {0, 0, 0}, uint32_t flags = kFlagFree,
                          Vec3 w = {0, 0, 0}) {
  GrainArrays& g = s.grains;
  const size_t i = g.size();
  g.resize(i + 1);
  g.x[i] = x.x, g.y[i] = x.y, g.z[i] = x.z, g.radius[i] = r;
  g.vx[i] = v.x, g.vy[i] = v.y, g.vz[i] = v.z;
  g.wx[i] = w.x, g.wy[i] = w.y, g.wz[i] = w.z;
  g.flags[i] = flags;
  s.history.clear_for(g.size());
  return uint32_t(i);
}

// sqrt(m_min / k_max) over the grains and their wall contacts, s.
inline Real time_scale(const State& s) {
  const auto& r = s.grains.radius;
  const Real rmin = *std::min_element(r.begin(), r.end());
  const Real rmax = *std::max_element(r.begin(), r.end());
  const Real m_min = grain_mass(rmin, s.params.material.rho_s);
  const Real k_max = contact_stiffness(s.params.material.E, rmax, rmax);
  return std::sqrt(m_min / k_max);
}

inline Real mass_of(const State& s, size_t i) { return grain_mass(s.grains.radius[i], s.params.material.rho_s); }
inline Real inertia_of(const State& s, size_t i) { return grain_inertia(s.grains.radius[i], s.params.material.rho_s); }

// Kinetic energy (translation + rotation), J.
inline Real kinetic_energy(const State& s) {
  const GrainArrays& g = s.grains;
  Real e = 0;
  for (size_t i = 0; i < g.size(); ++i) {
    e += Real(0.5) * mass_of(s, i) * (g.vx[i] * g.vx[i] + g.vy[i] * g.vy[i] + g.vz[i] * g.vz[i]);
    e += Real(0.5) * inertia_of(s, i) * (g.wx[i] * g.wx[i] + g.wy[i] * g.wy[i] + g.wz[i] * g.wz[i]);
  }
  return e;
}

inline Vec3 linear_momentum(const State& s) {
  const GrainArrays& g = s.grains;
  Vec3 p{0, 0, 0};
  for (size_t i = 0; i < g.size(); ++i) p += mass_of(s, i) * Vec3{g.vx[i], g.vy[i], g.vz[i]};
  return p;
}

// sum m x × v + I w about the origin, kg m^2/s.
inline Vec3 angular_momentum(const State& s) {
  const GrainArrays& g = s.grains;
  Vec3 l{0, 0, 0};
  for (size_t i = 0; i < g.size(); ++i) {
    l += mass_of(s, i) * cross(Vec3{g.x[i], g.y[i], g.z[i]}, Vec3{g.vx[i], g.vy[i], g.vz[i]});
    l += inertia_of(s, i) * Vec3{g.wx[i], g.wy[i], g.wz[i]};
  }
  return l;
}

// Upload, advance `steps`, download: the state after the run.
inline State run(Backend& b, const State& s, int64_t steps) {
  b.upload(s);
  b.advance(steps);
  State out = s;
  b.download(out);
  return out;
}

inline State run_cpu(const State& s, int64_t steps) {
  auto b = make_backend("cpu");
  return run(*b, s, steps);
}

// Damping, a modulated stress-controlled top wall resting on the packing and a step-like v_x(y)
// profile for its DRIVEN layer; grains of radius about r0 on a lattice of `spacing`; sets dt.
inline void load_packing_top(State& s, Real r0, Real spacing) {
  Real zmax = 0;
  for (size_t i = 0; i < s.grains.size(); ++i) zmax = std::max(zmax, s.grains.z[i] + s.grains.radius[i]);
  const Real k = contact_stiffness(s.params.material.E, r0, r0);
  const Real m = grain_mass(r0, s.params.material.rho_s);
  s.params.material.gamma_n = Real(0.3) * std::sqrt(k * m);
  s.params.top.mode = int32_t(TopWallMode::kStress);
  s.params.top.z = zmax - Real(0.002) * r0;
  s.params.top.mass = Real(4) * m;
  s.params.top.sigma0 = Real(0.002) * k * r0 / (spacing * spacing);
  s.params.top.sigma_amp = Real(0.2) * s.params.top.sigma0;
  s.params.top.sigma_freq = Real(10);
  s.params.profile.n = 2;
  s.params.profile.y[0] = Real(0.45) * s.params.domain.length.y;
  s.params.profile.vx[0] = 0;
  s.params.profile.y[1] = Real(0.55) * s.params.domain.length.y;
  s.params.profile.vx[1] = Real(0.05);
  s.params.dt = Real(0.07) * time_scale(s);
}

// A jittered lattice of nx x ny x nz polydisperse grains (radius r0 * (radius0 + radius_span * u),
// u uniform in [-1, 1]) on the bottom plane, with random velocities and angular velocities and a
// stress-controlled top wall resting on the top layer, which is DRIVEN by a step-like v_x(y)
// profile; x periodic, y periodic or bounded by side walls.
struct LatticePacking {
  int nx = 6, ny = 6, nz = 5;
  double spacing = 2;  // lattice step, r0
  double radius0 = 1, radius_span = 0.02;
  double jitter = 0.03;       // horizontal jitter, lattice steps
  double layer_step = 0.99;   // vertical step between layers, lattice steps (< 1: initial overlaps)
  bool fixed_bottom = false;  // the bottom layer FIXED
  bool periodic_y = true;
};

inline State lattice_packing(uint64_t seed, const LatticePacking& o) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const Real r0 = Real(0.01);
  const Real spacing = Real(o.spacing) * r0;
  const int nx = o.nx, ny = o.ny, nz = o.nz;
  State s = empty_state({0, 0, 0}, {nx * spacing, ny * spacing, (nz + 2) * spacing}, true);
  s.params.domain.periodic_y = o.periodic_y ? 1 : 0;
  s.params.material.E = Real(1e6);
  s.params.material.mu = Real(0.4);
  s.params.gravity = {0, 0, Real(-9.81)};
  s.params.bottom_wall = 1;
  s.params.max_contacts = 24;
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i) {
        const Real r = r0 * Real(o.radius0 + o.radius_span * u(rng));
        const Vec3 x{(i + Real(0.5) + Real(o.jitter) * Real(u(rng))) * spacing,
                     (j + Real(0.5) + Real(o.jitter) * Real(u(rng))) * spacing, r0 + k * spacing * Real(o.layer_step)};
        const Vec3 v{Real(0.05 * u(rng)), Real(0.05 * u(rng)), Real(0.05 * u(rng))};
        const Vec3 w{Real(2 * u(rng)), Real(2 * u(rng)), Real(2 * u(rng))};
        const uint32_t flags = k == 0 && o.fixed_bottom ? kFlagFixed : (k == nz - 1 ? kFlagDriven : kFlagFree);
        add_grain(s, x, r, v, flags, w);
      }
  load_packing_top(s, r0, spacing);
  return s;
}

// A settling packing with slight initial overlaps, so that contacts form, slip and end during a
// short run (periodic x/y, nothing FIXED).
inline State settling_packing(uint64_t seed, int nx = 6, int ny = 6, int nz = 5) {
  LatticePacking o;
  o.nx = nx, o.ny = ny, o.nz = nz;
  return lattice_packing(seed, o);
}

}  // namespace tillsim::test
