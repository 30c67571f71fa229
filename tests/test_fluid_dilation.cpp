// Verification of the dphi/dt coupling of eq. 5 on the CPU backend: a packing dilating at a
// uniform, prescribed rate under a drained top. The grains move (not a rigid frame): the porosity,
// its rate and the source come from the grain -> grid step, the pressure from the solve.
//
// With a uniform dphi/dt = R, no flow at the bottom (z = 0) and p = 0 at the drained top (z = H,
// the top wall's plane), eq. 5 is the diffusion equation with a uniform source
//   dp/dt = D d2p/dz2 + S,  D = k / (beta_f phi eta),  S = -R / (beta_f phi (1 - phi)),
// with p(z, 0) = 0; its series solution (lambda_m = (2m + 1) pi / (2H)) is
//   p(z, t) = sum_m 2 S (-1)^m / (D H lambda_m^3) cos(lambda_m z) (1 - exp(-D lambda_m^2 t)),
// which tends to the steady drop p = S (H^2 - z^2) / (2D) < 0 (dilation sucks water in).
//
// Discretisation: the finite-volume stencil is second order in h, backward Euler first order in
// dt_f, and the source starts one fluid step late (dphi/dt = 0 on the first step). With
// D dt_f / h^2 held fixed, dt_f ~ h^2 and the whole error is O(h^2): halving h must cut it by 4
// (more than the halving a first-order error would give). The test asserts the ratio >= 3 and a
// fine-grid error below the coarse one divided by that ratio, plus an absolute bound: the coarse
// error (H/h = 20.96, D dt_f/h^2 = 2) is a few 1e-3 of the steady drop, so 1 % bounds it with
// room for round-off, not for a wrong coupling (a missing 1/(1 - phi) alone is a 60 % error) nor
// for a drained face at the centre of the wall's cell layer instead of the wall (0.46 h below it:
// 1.1-3.5e-2 of the drop at H/h = 20.96, converging to first order only; at the wall 1.0-1.7e-3).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "backend_spec.h"
#include "fluid_conformance.h"
#include "test_support.h"
#include "tillsim/physics/fluid.h"

namespace tillsim {
namespace {

using test::v3;

// Grains of radius 0.45 h, one per fluid cell column and layer (3 x 3 columns, periodic in x, y),
// in layers 0..n_layers-1; layer k moves up at v_k = (k + 1) h eps_dot, so that every cell's
// share of solid volume falls by the same h eps_dot t / h (the trilinear weights of neighbouring
// layers differ by exactly that): dphi/dt = (V_grain / h^3) eps_dot in every cell. The top wall is
// fixed inside the last grain layer's cell, just above its grains and 0.46 h above its centre: the
// drained face (the empty layer above is Dirichlet).
// Grains are heavy (no gravity, negligible seepage acceleration) so they keep their velocity.
struct DilationCase {
  int n_layers;       // grain layers, under the wall at z = H = (n_layers - 0.04) h (the drained face)
  double h = 0.01;    // m
  double r_dt = 2.0;  // D dt_f / h^2
  double eps_dot;     // 1/s
  State s;
  double D = 0, R = 0, S = 0, H = 0;
};

DilationCase dilation_case(int n_layers, double T_end) {
  DilationCase c;
  c.n_layers = n_layers;
  const int nxy = 3, nz = n_layers + 1;
  const double h = c.h, r = 0.45 * h;
  State& s = c.s;
  s = test::empty_state({0, 0, 0}, v3(nxy * h, nxy * h, nz * h), true);
  s.params.material.E = Real(1e6);
  s.params.material.rho_s = Real(1e15);  // kg/m^3: the fluid force cannot change the velocities
  FluidParams& f = s.params.fluid;
  f.enabled = 1;
  f.nx = nxy, f.ny = nxy, f.nz = nz;
  f.eta = Real(1e-3), f.beta_f = Real(4.5e-10), f.k_c = Real(1e-10), f.rho_f = Real(1000);
  f.max_iter = 100000;
  f.solver = int32_t(FluidSolver::kChebyshev);
  s.params.top.mode = int32_t(TopWallMode::kFixed);
  s.params.top.z = Real((n_layers - 0.04) * h);  // inside the last layer's cell, above its grains
  const double v_grain = 4.0 / 3.0 * M_PI * r * r * r;
  const double phi = 1 - v_grain / (h * h * h);
  c.H = double(s.params.top.z);
  c.D = double(kozeny_carman(Real(phi), f.k_c)) / (double(f.beta_f) * phi * double(f.eta));
  const double dt = c.r_dt * h * h / c.D;
  const double t_end = T_end * c.H * c.H / c.D;
  c.eps_dot = 1e-3 / (n_layers * t_end);  // the top layer moves 1e-3 h: Delta phi ~ 4e-7, k constant to 1e-5
  c.R = v_grain / (h * h * h) * c.eps_dot;
  c.S = -c.R / (double(f.beta_f) * phi * (1 - phi));
  s.params.dt = Real(dt);
  for (int k = 0; k < n_layers; ++k)
    for (int j = 0; j < nxy; ++j)
      for (int i = 0; i < nxy; ++i)
        test::add_grain(s, v3((i + 0.5) * h, (j + 0.5) * h, (k + 0.5) * h), Real(r),
                        v3(0, 0, (k + 1) * h * c.eps_dot));
  // 1e-13, or the Chebyshev round-off floor of this build where higher (single precision)
  s.params.fluid.tolerance = Real(fluid_test::chebyshev_tolerance(s, 1e-13));
  return c;
}

double dilation_series(const DilationCase& c, double z, double t) {
  double p = 0;
  for (int m = 0; m < 2000; ++m) {
    const double l = (2 * m + 1) * M_PI / (2 * c.H);
    const double term = 2 * c.S * (m % 2 ? -1 : 1) / (c.D * c.H * l * l * l) * std::cos(l * z) *
                        (1 - std::exp(-c.D * l * l * t));
    p += term;
  }
  return p;
}

// max over the cells below the wall |p - p_series| / |p_steady(0)| at the times T = D t / H^2.
std::vector<double> dilation_errors(int n_layers, const std::vector<double>& Ts) {
  DilationCase c = dilation_case(n_layers, Ts.back());
  auto b = test::make_backend_of("cpu");
  b->upload(c.s);
  const double scale = std::fabs(c.S) * c.H * c.H / (2 * c.D);
  std::vector<double> out;
  int64_t done = 0;
  for (double T : Ts) {
    const int64_t target = int64_t(std::llround(T * c.H * c.H / c.D / double(c.s.params.dt)));
    b->advance(target - done);
    done = target;
    State st = c.s;
    b->download(st);
    EXPECT_EQ(b->status().fluid_unconverged_total, 0);
    double worst = 0;
    for (int k = 0; k < n_layers; ++k)
      for (int q = 0; q < 9; ++q) {
        const double z = (k + 0.5) * c.h;
        const double p = double(st.fluid.p[size_t(k) * 9 + size_t(q)]);
        worst = std::max(worst, std::fabs(p - dilation_series(c, z, double(st.time.t))) / scale);
      }
    // the porosity rate the grains gave the grid is the prescribed one, in every cell of the column
    for (int k = 0; k < n_layers; ++k)
      EXPECT_NEAR(double(st.fluid.dphi_dt[size_t(k) * 9]), c.R, 1e-6 * c.R) << "layer " << k;
    std::printf("[dilation] H/h = %.1f  T = %.2f  max |p - p_series| / |p_steady(0)| = %.3e (steady drop %.4g Pa)\n",
                c.H / c.h, T, worst, scale);
    out.push_back(worst);
  }
  return out;
}

TEST(FluidDilation, UniformDilationUnderADrainedTopFollowsTheSeriesWithSecondOrderConvergence) {
  // The top layer moves 1e-3 h in the run: phi changes by ~4e-7, a few single-precision spacings
  // of phi ~ 0.6 (6e-8), so a float build does not resolve the grains' dphi/dt to the 1e-6 asked.
  if (std::numeric_limits<Real>::digits < std::numeric_limits<double>::digits)
    GTEST_SKIP() << "the case's porosity change (~4e-7) is a few single-precision spacings; a double build runs it";
  const std::vector<double> Ts{0.05, 0.2, 0.6};
  const std::vector<double> coarse = dilation_errors(21, Ts);  // H = 20.96 h
  const std::vector<double> fine = dilation_errors(42, Ts);    // H = 41.96 h: h about halved
  for (size_t i = 0; i < Ts.size(); ++i) {
    EXPECT_LT(coarse[i], 1e-2) << "T = " << Ts[i];
    EXPECT_GE(coarse[i] / fine[i], 3.0) << "T = " << Ts[i] << ": not second order";
  }
}

}  // namespace
}  // namespace tillsim
