// Pore-pressure verification bodies, run once per backend (test_fluid.cpp instantiates them for
// "cpu" and "cuda"; a backend without the fluid stage is skipped). Each takes a backend name.
#pragma once
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "backend_spec.h"
#include "state_compare.h"
#include "test_support.h"
#include "tillsim/contact_load.h"
#include "tillsim/error.h"
#include "tillsim/fluid.h"
#include "tillsim/physics/fluid.h"

namespace tillsim::fluid_test {

using test::v3;

// A rigid porous frame: nx x ny x nz fluid cells of size h (the domain), uniform porosity `phi`
// held fixed, one FIXED grain (radius h/4) so the grain machinery runs, no gravity, no walls.
inline State porous_frame(int nx, int ny, int nz, double h, double phi, double p0, bool periodic = true) {
  State s = test::empty_state({0, 0, 0}, v3(nx * h, ny * h, nz * h), periodic);
  s.params.material.E = Real(1e6);
  test::add_grain(s, v3(0.5 * h, 0.5 * h, 0.5 * h), Real(0.25 * h), {0, 0, 0}, kFlagFixed);
  FluidParams& f = s.params.fluid;
  f.enabled = 1;
  f.nx = nx, f.ny = ny, f.nz = nz;
  f.eta = Real(1e-3);
  f.beta_f = Real(4.5e-10);
  f.k_c = Real(1e-10);
  f.rho_f = Real(1000);
  f.fixed_porosity = 1;
  f.tolerance = Real(1e-12);
  f.max_iter = 100000;
  const size_t nc = size_t(nx) * size_t(ny) * size_t(nz);
  s.fluid.phi.assign(nc, Real(phi));
  s.fluid.p.assign(nc, Real(p0));
  return s;
}

inline Real diffusivity(const State& s, Real phi) {
  const FluidParams& f = s.params.fluid;
  return kozeny_carman(phi, f.k_c) / (f.beta_f * phi * f.eta);
}

// A solve tolerance of `wanted`, or the Chebyshev round-off floor of s (FluidNumbers) where
// that is higher: a single-precision build refuses a tolerance below it, which the sweeps would
// never reach (double's floor is far below the tests' tolerances).
inline double chebyshev_tolerance(State s, double wanted) {
  s.params.fluid.solver = int32_t(FluidSolver::kChebyshev);
  return std::max(wanted, double(fluid_numbers(s).chebyshev_floor));
}

// Terzaghi: p(zeta, T) = sum 4 p0/((2m+1) pi) sin((2m+1) pi zeta/(2H)) exp(-(2m+1)^2 pi^2 T/4),
// zeta = H - z the distance from the drained top, T = D t / H^2.
inline double terzaghi(double p0, double zeta, double H, double T) {
  double p = 0;
  for (int m = 0; m < 400; ++m) {
    const double a = (2 * m + 1) * M_PI;
    const double term = 4 * p0 / a * std::sin(a * zeta / (2 * H)) * std::exp(-a * a * T / 4);
    p += term;
    if (T > 0 && std::fabs(term) < 1e-16 * p0) break;
  }
  return p;
}

// 1-D consolidation of a loaded column (excess p0 everywhere at t = 0), drained top (p = 0 in the
// top cell layer, whose centre is z = H), no-flow bottom: the profile follows the analytic series
// within 1% of p0 at T = 0.05, 0.1, 0.2, 0.5.
inline void terzaghi_consolidation(const std::string& backend, FluidSolver solver = FluidSolver::kJacobi) {
  const int nz = 40;
  const double h = 0.01, phi = 0.3, p0 = 1e4;
  State s = porous_frame(3, 3, nz, h, phi, p0);
  s.params.fluid.solver = int32_t(solver);
  const double H = (nz - 0.5) * h;
  const double D = double(diffusivity(s, Real(phi)));
  const double T_end = 0.5;
  const int64_t steps_total = 2000;
  s.params.dt = Real(T_end * H * H / D / double(steps_total));
  if (solver == FluidSolver::kChebyshev) s.params.fluid.tolerance = Real(chebyshev_tolerance(s, 1e-12));
  auto b = test::make_backend_of(backend);
  b->upload(s);
  int64_t done = 0;
  for (double T : {0.05, 0.1, 0.2, 0.5}) {
    const int64_t target = int64_t(std::llround(T / T_end * double(steps_total)));
    b->advance(target - done);
    done = target;
    State out = s;
    b->download(out);
    const double Tn = D * double(out.time.t) / (H * H);
    double worst = 0;
    for (int k = 0; k < nz; ++k) {
      const double z = (k + 0.5) * h;
      const double an = terzaghi(p0, H - z, H, Tn);
      for (int c = 0; c < 9; ++c) {
        const double num = double(out.fluid.p[size_t(k) * 9 + size_t(c)]);
        worst = std::max(worst, std::fabs(num - an) / p0);
      }
    }
    EXPECT_LT(worst, 0.01) << "T = " << Tn;
    std::printf("[terzaghi %s] T = %.3f  max |p - p_analytic| / p0 = %.2e\n", backend.c_str(), Tn, worst);
    const BackendStatus st = b->status();
    EXPECT_EQ(st.fluid_unconverged_total, 0);
  }
}

// Terzaghi under a top wall between cell centres: the drained face is the wall's plane z_w (not
// the centre of a cell layer), so the series with H = z_w must hold, to second order in h. A
// rigid frame of uniform porosity (the cells above the wall too) in a column of N + 1 layers
// with the wall at z_w = (N - 1 + frac) h; D dt/h^2 = 2 fixed, so dt ~ h^2 and the whole error is
// O(h^2). Returns max |p - p_series| / p0 over the cells below the wall at T = 0.1, 0.3.
// Measured (CPU): at N = 20 the face at the centre of the wall's cell layer (the old placement)
// costs 1.2-2.7e-2 of p0 and halving h only halves it; at z_w 2.9-7.7e-3, and halving h divides
// it by 4.0-4.1.
inline std::vector<double> terzaghi_under_wall_errors(const std::string& backend, int N, double frac) {
  const double h = 1.0 / N, phi = 0.3, p0 = 1e4;
  State s = porous_frame(3, 3, N + 1, h, phi, p0);
  s.params.fluid.solver = int32_t(FluidSolver::kChebyshev);
  s.params.top.mode = int32_t(TopWallMode::kFixed);
  const double H = (N - 1 + frac) * h;
  s.params.top.z = Real(H);
  const double D = double(diffusivity(s, Real(phi)));
  s.params.dt = Real(2 * h * h / D);
  s.params.fluid.tolerance = Real(chebyshev_tolerance(s, 1e-12));
  auto b = test::make_backend_of(backend);
  b->upload(s);
  std::vector<double> out;
  int64_t done = 0;
  for (double T : {0.1, 0.3}) {
    const int64_t target = int64_t(std::llround(T * H * H / D / double(s.params.dt)));
    b->advance(target - done);
    done = target;
    State st = s;
    b->download(st);
    EXPECT_EQ(b->status().fluid_unconverged_total, 0);
    const double Tn = D * double(st.time.t) / (H * H);
    double worst = 0;
    for (int k = 0; (k + 0.5) * h < H; ++k) {
      const double an = terzaghi(p0, H - (k + 0.5) * h, H, Tn);
      for (int c = 0; c < 9; ++c)
        worst = std::max(worst, std::fabs(double(st.fluid.p[size_t(k) * 9 + size_t(c)]) - an) / p0);
    }
    std::printf("[terzaghi under a wall %s] N = %d, z_w = (N - 1 + %.2f) h, T = %.2f: max |p - p_series| / p0 = %.2e\n",
                backend.c_str(), N, frac, Tn, worst);
    out.push_back(worst);
  }
  return out;
}

// The wall 0.75 h above the last unknown centre (the face reaches into the Dirichlet cell) and
// 0.25 h above it (inside the last unknown cell): below 1 % of p0 at N = 20 (the old placement:
// up to 2.7e-2) and second order (error ratio >= 3 when h is halved; the old one: 1.8-2.2).
inline void terzaghi_under_wall(const std::string& backend) {
  for (double frac : {0.25, 0.75}) {
    const std::vector<double> coarse = terzaghi_under_wall_errors(backend, 20, frac);
    const std::vector<double> fine = terzaghi_under_wall_errors(backend, 40, frac);
    for (size_t i = 0; i < coarse.size(); ++i) {
      EXPECT_LT(coarse[i], 1e-2) << "frac " << frac << " time " << i;
      EXPECT_GE(coarse[i] / fine[i], 3.0) << "frac " << frac << " time " << i << ": not second order";
    }
  }
}

// Steady state with a fixed top pressure and an imposed horizontal gradient over a layered
// (z-dependent) porosity: p = p_top everywhere to round-off, and q = -(k/eta) G.
inline void steady_gradient(const std::string& backend, bool periodic) {
  const int nx = 4, ny = 5, nz = 6;
  const double h = 0.02;
  State s = porous_frame(nx, ny, nz, h, 0.3, 0.0, periodic);
  FluidParams& f = s.params.fluid;
  f.p_top = Real(1234.5);
  f.grad_x = Real(300);
  f.grad_y = Real(-200);
  // Fixed-pressure sides where not periodic (a no-flow side would need grad p = -G there).
  f.side_bc_x = int32_t(FluidSideBC::kFixedPressure);
  f.side_bc_y = int32_t(FluidSideBC::kFixedPressure);
  f.tolerance = Real(1e-15);
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(0.25, 0.5);
  for (int k = 0; k < nz; ++k) {
    const Real phi = Real(u(rng));
    for (int c = 0; c < nx * ny; ++c) s.fluid.phi[size_t(k) * nx * ny + size_t(c)] = phi;
  }
  // Fixed-pressure sides: start 1% off the steady state (random); fluid steps of D dt/h^2 = 1 in
  // the least diffusive layer drain it below round-off within 100 steps. Periodic sides (drained
  // through the top only, a slow Jacobi): start on the steady state, which the scheme must keep.
  std::uniform_real_distribution<double> up(-0.01, 0.01);
  for (auto& p : s.fluid.p) p = periodic ? f.p_top : f.p_top * Real(1 + up(rng));
  s.params.dt = Real(h * h / double(diffusivity(s, Real(0.25))));  // the least diffusive layer
  auto b = test::make_backend_of(backend);
  const State out = test::run(*b, s, periodic ? 20 : 100);
  EXPECT_EQ(b->status().fluid_unconverged_total, 0);
  double worst = 0;
  for (Real p : out.fluid.p) worst = std::max(worst, std::fabs(double(p) - double(f.p_top)));
  EXPECT_LT(worst / double(f.p_top), test::roundoff(periodic ? 1e-14 : 1e-13)) << "periodic " << periodic;
  const FluidDerivedFields d = fluid_derived_fields(out);
  ASSERT_EQ(d.qx.size(), out.fluid.p.size());
  for (size_t c = 0; c < d.qx.size(); ++c) {
    const double kx = double(out.fluid.k[c]) / double(f.eta);
    EXPECT_NEAR(double(d.qx[c]), -kx * double(f.grad_x), test::roundoff(1e-9) * kx * 300);
    EXPECT_NEAR(double(d.qy[c]), -kx * double(f.grad_y), test::roundoff(1e-9) * kx * 300);
    EXPECT_NEAR(double(d.qz[c]), 0.0, test::roundoff(1e-9) * kx * 300);
  }
  std::printf("[steady %s periodic=%d] max |p - p_top| / p_top = %.2e\n", backend.c_str(), int(periodic),
              worst / double(f.p_top));
}

// Grains of radius r on a simple-cubic lattice of spacing a (8 x 8 x 8), fluid cells of 2a:
// porosity 1 - (4/3 pi r^3)/a^3 (= 1 - pi/6 for touching grains) away from the bottom and top
// layers, k = k_c phi^3/(1-phi)^2 there, and vbar = the grains' common velocity.
inline void lattice_porosity(const std::string& backend) {
  const double a = 0.02, r = 0.5 * a * (1 - 1e-9);
  const int n = 8;
  State s = test::empty_state({0, 0, 0}, v3(n * a, n * a, n * a), true);
  s.params.material.E = Real(1e6);
  const Vec3 vel = v3(0.01, -0.02, 0.005);
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) test::add_grain(s, v3((i + 0.5) * a, (j + 0.5) * a, (k + 0.5) * a), Real(r), vel);
  FluidParams& f = s.params.fluid;
  f.enabled = 1;
  f.nx = f.ny = f.nz = n / 2;
  f.k_c = Real(1e-10);
  s.params.dt = Real(1e-5);
  auto b = test::make_backend_of(backend);
  b->upload(s);
  State out = s;
  b->download(out);
  const double expect = 1 - 4.0 / 3.0 * M_PI * r * r * r / (a * a * a);
  EXPECT_NEAR(expect, 1 - M_PI / 6, 1e-8);
  ASSERT_EQ(out.fluid.phi.size(), size_t(64));
  for (int k = 1; k < 3; ++k)
    for (int c = 0; c < 16; ++c) {
      const size_t q = size_t(k) * 16 + size_t(c);
      EXPECT_NEAR(double(out.fluid.phi[q]), expect, test::roundoff(1e-12)) << "cell " << q;
      const double phi = double(out.fluid.phi[q]);
      EXPECT_NEAR(double(out.fluid.k[q]), 1e-10 * phi * phi * phi / ((1 - phi) * (1 - phi)),
                  test::roundoff(1e-12) * 1e-10);
    }
  for (size_t q = 0; q < out.fluid.phi.size(); ++q) {
    EXPECT_NEAR(double(out.fluid.vx[q]), double(vel.x), test::roundoff(1e-14)) << q;
    EXPECT_NEAR(double(out.fluid.vy[q]), double(vel.y), test::roundoff(1e-14)) << q;
    EXPECT_NEAR(double(out.fluid.vz[q]), double(vel.z), test::roundoff(1e-14)) << q;
    EXPECT_EQ(out.fluid.dphi_dt[q], Real(0)) << q;
  }
  // The total solid volume is conserved by the weights (they sum to one for every grain).
  double solid = 0;
  for (Real phi : out.fluid.phi) solid += (1 - double(phi)) * 8 * a * a * a;
  EXPECT_NEAR(solid, n * n * n * 4.0 / 3.0 * M_PI * r * r * r, test::roundoff(1e-12));
  // A uniform porosity field gives k exactly k_c phi^3/(1-phi)^2 in every cell.
  State u = porous_frame(4, 4, 4, 0.02, 0.37, 0.0);
  b->upload(u);
  b->download(u);
  const Real k_expect = u.params.fluid.k_c * Real(0.37 * 0.37 * 0.37 / (0.63 * 0.63));
  for (Real k : u.fluid.k) EXPECT_NEAR(double(k), double(k_expect), test::roundoff(1e-15) * double(k_expect));
}

// Seepage and buoyancy: grains at random positions in a fluid at rest (uniform p) under an
// imposed gradient G feel exactly -V G - rho_f V g.
inline void seepage_force(const std::string& backend) {
  State s = porous_frame(5, 4, 6, 0.02, 0.35, 500.0);
  s.params.fluid.p_top = Real(500);
  s.params.fluid.grad_x = Real(-2500);
  s.params.fluid.grad_y = Real(700);
  s.params.gravity = v3(0, 0, -9.81);
  s.grains.resize(0);
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> ux(0, 0.1), uy(0, 0.08), uz(0.0, 0.12);
  for (int i = 0; i < 12; ++i) {                         // sparse: no two touch (r = 1 mm)
    const double z = uz(rng), y = uy(rng), x = ux(rng);  // a fixed order (see test::v3_draw)
    test::add_grain(s, v3(x, y, z), Real(0.001) * Real(1 + 0.1 * i), {0, 0, 0}, kFlagFixed);
  }
  s.params.dt = Real(1e-4);
  auto b = test::make_backend_of(backend);
  const State out = test::run(*b, s, 3);
  for (size_t i = 0; i < out.grains.size(); ++i) {
    const double r = double(out.grains.radius[i]);
    const double V = 4.0 / 3.0 * M_PI * r * r * r;
    const double fx = -V * -2500, fy = -V * 700, fz = 1000 * V * 9.81;
    const double tol = test::roundoff(1e-12) * std::fabs(fx);
    EXPECT_NEAR(double(out.fluid.grain_fx[i]), fx, tol) << i;
    EXPECT_NEAR(double(out.fluid.grain_fy[i]), fy, tol) << i;
    EXPECT_NEAR(double(out.fluid.grain_fz[i]), fz, tol) << i;
    // No contacts: the total force is the fluid force.
    EXPECT_EQ(out.grains.fx[i], out.fluid.grain_fx[i]);
    EXPECT_EQ(out.grains.fz[i], out.fluid.grain_fz[i]);
  }
}

// max_iter = 1 cannot converge a transient: each step is reported (count, residual) and the run
// stops after max_unconverged consecutive ones, with a message naming the step and residual.
inline void nonconvergence_stops(const std::string& backend) {
  State s = porous_frame(3, 3, 10, 0.01, 0.3, 1e4);
  s.params.fluid.max_iter = 1;
  s.params.fluid.max_unconverged = 3;
  const double D = double(diffusivity(s, Real(0.3)));
  s.params.dt = Real(0.5 * 1e-4 / D);
  auto b = test::make_backend_of(backend);
  b->upload(s);
  b->advance(2);
  BackendStatus st = b->status();
  EXPECT_EQ(st.fluid_unconverged_total, 2);
  EXPECT_EQ(st.fluid_unconverged_run, 2);
  EXPECT_EQ(st.fluid_iterations, 1);
  EXPECT_GT(double(st.fluid_residual), double(s.params.fluid.tolerance));
  try {
    b->advance(5);
    FAIL() << "no error after 3 unconverged fluid steps";
  } catch (const RunError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("did not converge for 3 consecutive"), std::string::npos) << m;
    EXPECT_NE(m.find("at step 3"), std::string::npos) << m;
    EXPECT_NE(m.find("residual"), std::string::npos) << m;
    EXPECT_EQ(m.find('\n'), std::string::npos) << m;
  }
}

// A field gone NaN (a diverged state) is never "converged": the max-reduction keeps the NaN on
// both backends, whatever the order, and the step is counted as unconverged with residual NaN.
inline void nan_field_not_converged(const std::string& backend) {
  for (FluidSolver solver : {FluidSolver::kJacobi, FluidSolver::kChebyshev}) {
    State s = porous_frame(4, 4, 6, 0.01, 0.3, 1e3);
    s.params.fluid.solver = int32_t(solver);
    s.params.fluid.max_unconverged = 100;
    s.fluid.p[17] = Real(NAN);
    s.params.dt = Real(0.5 * 1e-4 / double(diffusivity(s, Real(0.3))));
    auto b = test::make_backend_of(backend);
    b->upload(s);
    b->advance(1);
    const BackendStatus st = b->status();
    EXPECT_EQ(st.fluid_unconverged_total, 1) << int(solver);
    EXPECT_TRUE(std::isnan(double(st.fluid_residual))) << int(solver) << ": residual " << st.fluid_residual;
  }
}

// A settling packing with the fluid coupled (porosity from the grains, dphi/dt, vbar, forces):
// the same input gives the same bits, and a run continued from its downloaded state equals the
// uninterrupted run (fluid arrays included).
inline State coupled_packing() {
  State s = test::settling_packing(11);
  FluidParams& f = s.params.fluid;
  f.enabled = 1;
  f.nx = 3, f.ny = 3, f.nz = 4;
  f.eta = Real(1e-3);
  f.beta_f = Real(1e-6);
  f.k_c = Real(1e-9);
  f.p_top = Real(10);
  f.p_top_amp = Real(5);
  f.p_top_freq = Real(50);
  f.grad_x = Real(100);
  f.n_dem = 3;
  f.tolerance = Real(1e-10);
  s.params.gravity = v3(0, 0, -9.81);
  s.params.dt = Real(0.05) * test::time_scale(s);
  return s;
}

inline void coupled_restart(const std::string& backend) {
  const State s = coupled_packing();
  auto b = test::make_backend_of(backend);
  const State full = test::run(*b, s, 60);
  const State again = test::run(*b, s, 60);
  test::expect_states_equal(full, again, "the same run twice");
  const State half = test::run(*b, s, 31);  // not a multiple of n_dem
  const State cont = test::run(*b, half, 29);
  test::expect_states_equal(full, cont, "60 steps vs 31 + 29");
  // The fluid did something: porosity changes, pressures differ from p_top.
  double dmax = 0;
  for (Real v : full.fluid.dphi_dt) dmax = std::max(dmax, std::fabs(double(v)));
  EXPECT_GT(dmax, 0.0);
  double pdev = 0;
  for (Real p : full.fluid.p) pdev = std::max(pdev, std::fabs(double(p) - double(full.fluid.p.back())));
  EXPECT_GT(pdev, 0.0);
}

// Eq. 6 (mobilisation by a horizontal pressure gradient). A loaded layer: grains (apart from each
// other) squeezed between the frictional bottom plane and a fixed top wall that carries N_t per
// grain, pushed along x by the seepage force F = V |G| of an imposed gradient G. Eq. 6 neglects
// rotation; with it, a grain between two planes at rest needs equal friction at both contacts
// (torque balance about its centre), T_bottom = T_top = F/2, and the top one, with the smaller
// normal force, slips first: the layer stays put for V |G| < 2 mu N_t and moves above. The
// gradient is ramped in 2 % steps (a step load would overshoot the static force by up to 2x).
// Measured (CPU): dx = 1.2e-5 m at 0.99 G*, 5e-4 m and accelerating at 1.01 G*, 9e-3 m at 1.15 G*.
inline void mobilisation_threshold(const std::string& backend) {
  const double r = 0.01, h = 0.04;
  auto setup = [&] {
    State s = test::empty_state({0, 0, 0}, v3(4 * h, 3 * h, 3 * r), true);
    s.params.material.E = Real(1e6);
    s.params.material.mu = Real(0.4);
    s.params.material.gamma_n = Real(0.5);  // N s/m: settles the normal oscillation of the squeeze
    s.params.gravity = v3(0, 0, -9.81);
    s.params.bottom_wall = 1;
    s.params.top.mode = int32_t(TopWallMode::kFixed);
    s.params.top.z = Real(2 * r - 6e-5);  // ~3e-5 m overlap at each plane: N ~ 1 N, ~10 grain weights
    for (int i = 0; i < 4; ++i) test::add_grain(s, v3((i + 0.5) * h, (i % 3 + 0.5) * h, r - 3e-5), Real(r));
    FluidParams& f = s.params.fluid;
    f.enabled = 1;
    f.nx = 4, f.ny = 3, f.nz = 3;
    f.eta = Real(1e-3), f.beta_f = Real(4.5e-10), f.k_c = Real(1e-10), f.rho_f = Real(1000);
    f.fixed_porosity = 1;
    s.fluid.phi.assign(36, Real(0.4));
    s.fluid.p.assign(36, Real(0));
    s.params.dt = Real(0.05) * test::time_scale(s);
    return s;
  };
  auto b = test::make_backend_of(backend);
  State s = test::run(*b, setup(), 4000);  // settle: the normal oscillation decays (gamma_n)
  const double V = 4.0 / 3.0 * M_PI * r * r * r, mu = 0.4;
  const double n_top = std::fabs(double(s.params.top.force)) / 4;
  ASSERT_GT(n_top, 5 * 2600 * V * 9.81) << "the top wall does not load the layer";
  for (size_t i = 0; i < 4; ++i) ASSERT_LT(std::fabs(double(s.grains.vz[i])), 1e-4) << "not settled";
  const double g_star = 2 * mu * n_top / V;  // Pa/m
  // The eq. 6 load of each grain: both plane contacts, 2 N_t + W' (W' the buoyant weight).
  const double w_b = (2600 - 1000) * V * 9.81;
  const std::vector<Real> load = vertical_contact_load(s);
  for (size_t i = 0; i < 4; ++i) EXPECT_NEAR(double(load[i]), 2 * n_top + w_b, 1e-3 * n_top) << i;
  for (const double ratio : {0.97, 1.03}) {
    b->upload(s);
    SimParams p = s.params;
    for (int k = 1; k <= 50; ++k) {                     // ramp to ratio * G* in 50 steps of 0.02 G* ratio
      p.fluid.grad_x = Real(-ratio * g_star * k / 50);  // -G: the seepage force -V G points along +x
      b->set_params(p);
      b->advance(40);
    }
    b->advance(1500);  // hold
    State out = s;
    out.params.fluid = p.fluid;  // the gradient set through set_params
    b->download(out);
    if (ratio < 1) {
      // The reported eq. 6 ratio V |G| / (mu f_z) of the resting layer: ratio 2 N_t / (2 N_t + W').
      const FluidDerivedFields d = fluid_derived_fields(out);
      for (size_t i = 0; i < 4; ++i)
        EXPECT_NEAR(double(d.stability[i]), ratio * 2 * n_top / (2 * n_top + w_b), 2e-3) << i;
    }
    for (size_t i = 0; i < 4; ++i) {
      const double dx = double(out.grains.x[i]) - double(s.grains.x[i]);
      if (ratio < 1)
        EXPECT_LT(std::fabs(dx), 0.005 * r) << "grain " << i << " moved at " << ratio << " of 2 mu N_t / V";
      else
        EXPECT_GT(dx, 0.05 * r) << "grain " << i << " did not move at " << ratio << " of 2 mu N_t / V";
    }
  }
}

}  // namespace tillsim::fluid_test
