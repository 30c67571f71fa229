// Pore-pressure stage: verification per backend (fluid_conformance.h) and CPU/host unit tests
// (weights, stencil against a direct sparse solve, setup checks, format, info).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>

#include <cstdio>
#include <sstream>
#include <type_traits>
#include <limits>

#include "backend_conformance.h"
#include "fluid_conformance.h"
#include "tillsim/fluid.h"
#include "tillsim/format.h"
#include "tillsim/info.h"
#include "tillsim/validate.h"

#if defined(TILLSIM_TEST_HAVE_EIGEN)
#include <Eigen/Sparse>
#include <Eigen/SparseLU>
#endif

namespace tillsim {
namespace {

using test::v3;

class Fluid : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    std::string why;
    auto b = conformance::try_backend(GetParam(), &why);
    if (!b) GTEST_SKIP() << GetParam() << " backend unavailable: " << why;
    if (!b->supports_fluid()) GTEST_SKIP() << GetParam() << " backend has no fluid stage yet";
  }
};

TEST_P(Fluid, TerzaghiConsolidation) { fluid_test::terzaghi_consolidation(GetParam()); }
TEST_P(Fluid, TerzaghiConsolidationChebyshev) {
  fluid_test::terzaghi_consolidation(GetParam(), FluidSolver::kChebyshev);
}
TEST_P(Fluid, TerzaghiDrainedAtATopWallBetweenCellCentres) { fluid_test::terzaghi_under_wall(GetParam()); }
TEST_P(Fluid, SteadyStateWithImposedGradientPeriodic) { fluid_test::steady_gradient(GetParam(), true); }
TEST_P(Fluid, SteadyStateWithImposedGradientFixedPressureSides) { fluid_test::steady_gradient(GetParam(), false); }
TEST_P(Fluid, LatticePorosityAndPermeability) { fluid_test::lattice_porosity(GetParam()); }
TEST_P(Fluid, SeepageForceAndBuoyancy) { fluid_test::seepage_force(GetParam()); }
TEST_P(Fluid, NonConvergenceReportedThenStops) { fluid_test::nonconvergence_stops(GetParam()); }
TEST_P(Fluid, NaNFieldIsNeverConverged) { fluid_test::nan_field_not_converged(GetParam()); }
TEST_P(Fluid, CoupledRestartEqualsUninterruptedRun) { fluid_test::coupled_restart(GetParam()); }
TEST_P(Fluid, Eq6LoadedLayerStaysBelowAndMovesAboveTheFrictionThreshold) {
  fluid_test::mobilisation_threshold(GetParam());
}

INSTANTIATE_TEST_SUITE_P(Backends, Fluid,
                         ::testing::Values(std::string("cpu"), std::string("cpu:verlet"), std::string("cuda"),
                                           std::string("cuda:verlet")),
                         [](const ::testing::TestParamInfo<std::string>& i) {
                           std::string name = i.param;
                           std::replace(name.begin(), name.end(), ':', '_');
                           return name;
                         });

// ---------------------------------------------------------------------------------------------
// Physics functions

TEST(FluidPhysics, HatWeightsSumToOne) {
  // A grain anywhere in a 5-cell non-periodic axis gives weights summing to one.
  for (double x = 0.0; x <= 5.0; x += 0.0173) {
    double sum = 0;
    for (int i = 0; i < 5; ++i) sum += double(hat_weight(Real(x - (i + 0.5)), i == 0, i == 4));
    EXPECT_NEAR(sum, 1.0, test::roundoff(1e-12)) << x;
  }
}

TEST(FluidPhysics, InterpolationIsTheTransposeOfTheWeights) {
  FluidGrid g;
  g.nx = 4, g.ny = 1, g.nz = 1;
  g.origin = {0, 0, 0};
  g.h = {1, 1, 1};
  g.inv_h = {1, 1, 1};
  g.length = {4, 1, 1};
  for (int periodic = 0; periodic < 2; ++periodic)
    for (double x = 0.0; x < 4.0; x += 0.0371) {
      int32_t i0, i1;
      Real w;
      interp_axis(Real(x), 0, 1, 4, periodic, i0, i1, w);
      for (int i = 0; i < 4; ++i) {
        const Real u = min_image(Real(x - (i + 0.5)), Real(4), periodic);
        const Real hw = hat_weight(u, !periodic && i == 0, !periodic && i == 3);
        Real iw = 0;
        if (i == i0) iw += Real(1) - w;
        if (i == i1) iw += w;
        EXPECT_NEAR(double(hw), double(iw), test::roundoff(1e-12))
            << "x " << x << " cell " << i << " periodic " << periodic;
      }
    }
}

TEST(FluidPhysics, SourceTermOfALinearPorosityField) {
  // phi linear in x and z, uniform dphi/dt and vbar: src = eta/(1-phi) (dphi/dt + v.grad phi).
  SimParams p;
  p.domain.length = {Real(0.5), Real(0.4), Real(0.6)};
  p.domain.periodic_x = 0, p.domain.periodic_y = 1;
  p.fluid.nx = 5, p.fluid.ny = 4, p.fluid.nz = 6;
  p.fluid.eta = Real(2e-3);
  const FluidGrid g = make_fluid_grid(p);
  const size_t nc = g.n_cells();
  std::vector<Real> phi(nc), dphi(nc, Real(0.01)), vx(nc, Real(0.2)), vy(nc, Real(-0.1)), vz(nc, Real(0.3)), src(nc);
  for (uint32_t c = 0; c < nc; ++c) {
    int32_t i, j, k;
    fluid_ijk(c, g, i, j, k);
    const Vec3 x = fluid_centre(i, j, k, g);
    phi[c] = Real(0.3) + Real(0.1) * x.x - Real(0.05) * x.z;
  }
  FluidView f{};
  f.n_cells = uint32_t(nc);
  f.phi = phi.data(), f.dphi_dt = dphi.data(), f.vx = vx.data(), f.vy = vy.data(), f.vz = vz.data(), f.src = src.data();
  for (uint32_t c = 0; c < nc; ++c) {
    fluid_cell_source(c, g, p.fluid, f, g.nz);
    const double expect = 2e-3 / (1 - double(phi[c])) * (0.01 + 0.2 * 0.1 + 0.3 * -0.05);
    EXPECT_NEAR(double(src[c]), expect, test::roundoff(1e-12)) << c;
  }
}

// The drained face: the layers whose centre is at or above the wall are Dirichlet, the face sits
// at the wall, gap (0, h] above the last solved centre; without a wall the top layer's centre.
// Its coefficient is 1/(h R) (R = integral of dz/k), continuous in the gap, with the half-cell
// face 2 k_c/h^2 at gap = h/2 and the inner face's harmonic mean, bit for bit, at gap = h.
// p_top(t)'s phase 2 pi f t is taken from the double clock, in double, in every build (a float
// time at 1e5 s + 1/3 s is 2.6 ms late: 0.016 rad at 1 Hz).
TEST(FluidPhysics, TopPressurePhaseFromTheDoubleClock) {
  FluidParams f;
  f.p_top = Real(100);
  f.p_top_amp = Real(50);
  f.p_top_freq = Real(1);
  const double t = 1e5 + 1.0 / 3.0;
  const double want = 100.0 + 50.0 * std::sin(2 * 3.14159265358979323846 * t);
  EXPECT_NEAR(double(fluid_p_top(f, t)), want, 2 * std::numeric_limits<Real>::epsilon() * 150);
}

TEST(FluidPhysics, DrainedFaceSitsAtTheWall) {
  SimParams p;
  p.domain.length = {Real(0.3), Real(0.3), Real(1.0)};
  p.fluid.nx = 3, p.fluid.ny = 3, p.fluid.nz = 10;  // h = 0.1 m along z
  const FluidGrid g = make_fluid_grid(p);
  DrainedFace d = fluid_drained_face(g, p.top);  // no wall
  EXPECT_EQ(d.layer, 9);
  EXPECT_EQ(d.column, 10);
  EXPECT_EQ(d.gap, g.h.z);
  p.top.mode = int32_t(TopWallMode::kFixed);
  const struct {
    double z;
    int layer;
    double gap;
  } cases[] = {{0.62, 6, 0.07}, {0.68, 7, 0.03}, {0.65, 6, 0.1}, {0.97, 9, 0.1}, {0.02, 0, 0.1}, {0.06, 1, 0.01}};
  for (const auto& c : cases) {
    p.top.z = Real(c.z);
    d = fluid_drained_face(g, p.top);
    EXPECT_EQ(d.layer, c.layer) << "wall at " << c.z;
    EXPECT_EQ(d.column, c.layer) << "wall at " << c.z;
    EXPECT_NEAR(double(d.gap), c.gap, test::roundoff(1e-12)) << "wall at " << c.z;
  }
  const Real h = Real(0.1), ih2 = Real(100), kc = Real(2e-10), ku = Real(7e-10);
  EXPECT_EQ(darcy_drained_face(kc, ku, h, h, ih2), harmonic_mean(kc, ku) * ih2);
  EXPECT_NEAR(double(darcy_drained_face(kc, ku, Real(0.5) * h, h, ih2)), double(2 * kc * ih2),
              test::roundoff(1e-12) * double(kc * ih2));
  EXPECT_NEAR(double(darcy_drained_face(kc, ku, Real(0.25) * h, h, ih2)), double(4 * kc * ih2),
              test::roundoff(1e-12) * double(kc * ih2));
  // gap 0.75 h: h/2 in the cell (k_c), h/4 in the Dirichlet cell (k_up)
  EXPECT_NEAR(double(darcy_drained_face(kc, ku, Real(0.75) * h, h, ih2)),
              1 / (double(h) * (0.05 / double(kc) + 0.025 / double(ku))), test::roundoff(1e-12) * double(kc * ih2));
  const Real below = darcy_drained_face(kc, ku, h * Real(1 - 1e-9), h, ih2);
  EXPECT_NEAR(double(below), double(harmonic_mean(kc, ku) * ih2), test::roundoff(1e-8) * double(kc * ih2));
}

#if defined(TILLSIM_TEST_HAVE_EIGEN)
// The Jacobi solution of one implicit step equals a direct sparse solve (Eigen SparseLU) of the
// same discrete system, assembled here independently, on a random heterogeneous porosity field:
// without a top wall (variants 0, 1: periodic, fixed-pressure x sides) and under a wall between
// cell centres (2, 3: the drained face 0.3 h and 0.8 h above the centres of the last solved layer,
// within its cell and within the Dirichlet cell above).
class FluidSolverP : public ::testing::TestWithParam<FluidSolver> {};

TEST_P(FluidSolverP, EqualsDirectSparseSolve) {
  const FluidSolver solver = GetParam();
  const char* solver_name = fluid_solver_name(solver);
  for (int variant = 0; variant < 4; ++variant) {
    const int nx = 5, ny = 4, nz = 7;
    const double h = 0.02;
    const bool wall = variant >= 2;
    const double gap = variant == 2 ? 0.3 * h : 0.8 * h;  // under a wall: drained face above layer nz - 3
    State s = fluid_test::porous_frame(nx, ny, nz, h, 0.3, 0.0, variant != 1);
    if (wall) {
      s.params.top.mode = int32_t(TopWallMode::kFixed);
      s.params.top.z = Real((nz - 2.5) * h + gap);
    }
    FluidParams& f = s.params.fluid;
    f.p_top = Real(50);
    f.grad_x = Real(400);
    f.grad_y = Real(-150);
    f.side_bc_x = int32_t(FluidSideBC::kFixedPressure);
    f.side_bc_y = int32_t(FluidSideBC::kNoFlow);
    f.tolerance = Real(1e-15);
    f.solver = int32_t(solver);
    std::mt19937_64 rng(5 + variant);
    std::uniform_real_distribution<double> u(0.15, 0.7), up(-300, 300);
    for (auto& v : s.fluid.phi) v = Real(u(rng));
    for (auto& v : s.fluid.p) v = Real(up(rng));
    s.params.dt = Real(2.0 * h * h / double(fluid_test::diffusivity(s, Real(0.4))));
    const int k_top = wall ? nz - 2 : nz - 1;
    for (int c = k_top * nx * ny; c < nx * ny * nz; ++c) s.fluid.p[size_t(c)] = f.p_top;
    auto backend = make_backend("cpu");
    backend->upload(s);
    backend->advance(1);
    const BackendStatus st = backend->status();
    State out = s;
    backend->download(out);

    // Direct solve of the same backward-Euler system.
    const int nu = k_top * nx * ny;
    std::vector<Eigen::Triplet<double>> t;
    Eigen::VectorXd rhs(nu);
    auto K = [&](int i, int j, int k) {
      return double(kozeny_carman(s.fluid.phi[size_t((k * ny + j) * nx + i)], f.k_c));
    };
    auto hm = [](double a, double b) { return 2 * a * b / (a + b); };
    for (int k = 0; k < k_top; ++k)
      for (int j = 0; j < ny; ++j)
        for (int i = 0; i < nx; ++i) {
          const int c = (k * ny + j) * nx + i;
          const double phi = double(s.fluid.phi[size_t(c)]);
          const double C = double(f.beta_f) * phi * double(f.eta) / double(s.params.dt);
          double diag = C, b = C * double(s.fluid.p[size_t(c)]);
          const double kc = K(i, j, k);
          const int per[2] = {s.params.domain.periodic_x, s.params.domain.periodic_y};
          const int n2[2] = {nx, ny};
          const double G[2] = {double(f.grad_x), double(f.grad_y)};
          const bool fixed[2] = {true, false};
          for (int ax = 0; ax < 2; ++ax)
            for (int sgn = -1; sgn <= 1; sgn += 2) {
              int q = (ax == 0 ? i : j) + sgn;
              if (q < 0 || q >= n2[ax]) {
                if (per[ax]) {
                  q = (q + n2[ax]) % n2[ax];
                } else {
                  if (fixed[ax]) {
                    const double a = 2 * kc / (h * h);
                    diag += a;
                    b += a * (double(f.p_top) + G[ax] * sgn * h / 2);
                  }
                  continue;
                }
              }
              const int ii = ax == 0 ? q : i, jj = ax == 0 ? j : q;
              const double a = hm(kc, K(ii, jj, k)) / (h * h);
              diag += a;
              b += a * G[ax] * sgn * h;
              t.emplace_back(c, (k * ny + jj) * nx + ii, -a);
            }
          for (int sgn = -1; sgn <= 1; sgn += 2) {
            const int q = k + sgn;
            if (q < 0) continue;
            // the drained face under a wall: 1/(h R), R = integral of dz/k from the centre up
            const double a = wall && q == k_top ? (gap <= h / 2 ? kc / (h * gap)
                                                                : 1 / (h * (h / 2 / kc + (gap - h / 2) / K(i, j, q))))
                                                : hm(kc, K(i, j, q)) / (h * h);
            diag += a;
            if (q >= k_top)
              b += a * double(f.p_top);
            else
              t.emplace_back(c, (q * ny + j) * nx + i, -a);
          }
          t.emplace_back(c, c, diag);
          rhs[c] = b;
        }
    Eigen::SparseMatrix<double> A(nu, nu);
    A.setFromTriplets(t.begin(), t.end());
    Eigen::SparseLU<Eigen::SparseMatrix<double>> lu;
    lu.compute(A);
    ASSERT_EQ(lu.info(), Eigen::Success);
    const Eigen::VectorXd x = lu.solve(rhs);
    double worst = 0, scale = 0;
    for (int c = 0; c < nu; ++c) {
      worst = std::max(worst, std::fabs(double(out.fluid.p[size_t(c)]) - x[c]));
      scale = std::max(scale, std::fabs(x[c]));
    }
    EXPECT_LT(worst / scale, test::roundoff(1e-11)) << solver_name << " variant " << variant;
    const char* what[4] = {"periodic", "fixed-pressure x sides", "face 0.3 h above the centres", "face 0.8 h above"};
    std::printf("[%s vs SparseLU, %s] max |p - p_LU| / max|p| = %.2e after %d sweeps\n", solver_name, what[variant],
                worst / scale, st.fluid_iterations);
  }
}
INSTANTIATE_TEST_SUITE_P(Solvers, FluidSolverP, ::testing::Values(FluidSolver::kJacobi, FluidSolver::kChebyshev),
                         [](const auto& param_info) { return std::string(fluid_solver_name(param_info.param)); });

// Chebyshev takes far fewer sweeps than Jacobi on a stiff step (D dt/h^2 = 20), to the same answer.
TEST(FluidSolver, ChebyshevNeedsFarFewerSweepsThanJacobi) {
  int sweeps[2] = {0, 0};
  std::vector<Real> p[2];
  // 1e-10, or the Chebyshev round-off floor where that is higher (single precision), for both.
  double tolerance = 0;
  for (int which = 0; which < 2; ++which) {
    State s = fluid_test::porous_frame(6, 5, 12, 0.02, 0.35, 0.0);
    s.params.fluid.p_top = Real(100);
    s.params.fluid.solver = int32_t(which ? FluidSolver::kChebyshev : FluidSolver::kJacobi);
    std::mt19937_64 rng(9);
    std::uniform_real_distribution<double> u(0.25, 0.45);
    for (auto& v : s.fluid.phi) v = Real(u(rng));
    s.params.dt = Real(20 * 0.02 * 0.02 / double(fluid_test::diffusivity(s, Real(0.35))));
    if (which == 0) tolerance = fluid_test::chebyshev_tolerance(s, 1e-10);
    s.params.fluid.tolerance = Real(tolerance);
    auto b = make_backend("cpu");
    b->upload(s);
    b->advance(1);
    sweeps[which] = b->status().fluid_iterations;
    State out = s;
    b->download(out);
    p[which] = out.fluid.p;
  }
  double worst = 0;
  for (size_t c = 0; c < p[0].size(); ++c) worst = std::max(worst, std::fabs(double(p[0][c] - p[1][c])));
  std::printf("[stiff step] jacobi %d sweeps, chebyshev %d sweeps, max |dp| %.2e Pa\n", sweeps[0], sweeps[1], worst);
  EXPECT_LT(sweeps[1] * 4, sweeps[0]);
  // Both within ~1e-8 relative of the 100 Pa solution at tolerance 1e-10: a stop test's error is
  // proportional to its tolerance.
  EXPECT_LT(worst, 1e-5 * tolerance / 1e-10);
}
#endif

// A wall just above a cell centre makes the drained face's coefficient k_c/(h gap) huge; the
// Chebyshev bound must not follow it to 1 (the face's neighbour is fixed): Terzaghi steps under a
// wall 0.001 h above the centres take about the sweeps of a wall 0.25 h above them (counting the
// whole face in the bound took ten times as many).
TEST(FluidSolver, ChebyshevSweepsStayLowUnderAWallJustAboveACellCentre) {
  int sweeps[2] = {0, 0};
  const double gaps[2] = {0.25, 0.001};
  for (int which = 0; which < 2; ++which) {
    const int nz = 21;
    const double h = 0.05;
    State s = fluid_test::porous_frame(3, 3, nz, h, 0.3, 1e4);
    s.params.fluid.solver = int32_t(FluidSolver::kChebyshev);
    s.params.top.mode = int32_t(TopWallMode::kFixed);
    s.params.top.z = Real((nz - 1.5 + gaps[which]) * h);
    s.params.dt = Real(2 * h * h / double(fluid_test::diffusivity(s, Real(0.3))));
    auto b = make_backend("cpu");
    b->upload(s);
    for (int step = 0; step < 5; ++step) {
      b->advance(1);
      sweeps[which] += b->status().fluid_iterations;
    }
    EXPECT_EQ(b->status().fluid_unconverged_total, 0);
  }
  std::printf("[wall above a centre] sweeps of 5 steps: gap 0.25 h %d, gap 0.001 h %d\n", sweeps[0], sweeps[1]);
  EXPECT_LT(sweeps[1], 2 * sweeps[0]);
}

// ---------------------------------------------------------------------------------------------
// Setup checks, format, info

State checked_setup() {
  State s = fluid_test::porous_frame(4, 4, 4, 0.02, 0.3, 0.0);
  s.fluid.phi.clear();
  s.fluid.p.clear();
  s.params.fluid.fixed_porosity = 0;
  s.params.dt = Real(1e-5);
  s.time.t_end = 1, s.time.file_dt = Real(0.1);
  return s;
}

void expect_refused(const State& s, const std::string& section, const std::string& words) {
  try {
    validate_state(s, "in.bin");
    ADD_FAILURE() << "accepted; expected an error naming " << section;
  } catch (const InputError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("in.bin: section '" + section + "'"), std::string::npos) << m;
    EXPECT_NE(m.find(words), std::string::npos) << m;
    EXPECT_EQ(m.find('\n'), std::string::npos) << m;
  }
}

TEST(FluidSetup, GoodSetupAccepted) { EXPECT_NO_THROW(validate_state(checked_setup(), "in.bin")); }

TEST(FluidSetup, BadSetupsRefusedWithOneLine) {
  State s = checked_setup();
  s.params.fluid.nx = 2;
  expect_refused(s, "fluid/grid", "at least 3 cells");
  s = checked_setup();
  s.params.fluid.nz = 40;  // 2 mm cells, grain diameter 10 mm
  expect_refused(s, "fluid/grid", "smaller than the largest grain diameter");
  s = checked_setup();
  s.params.fluid.eta = 0;
  expect_refused(s, "fluid/eta", "must be finite and > 0");
  s = checked_setup();
  s.params.fluid.beta_f = Real(-1e-9);
  expect_refused(s, "fluid/beta_f", "must be finite and > 0");
  s = checked_setup();
  s.params.fluid.k_c = 0;
  expect_refused(s, "fluid/k_c", "must be finite and > 0");
  s = checked_setup();
  s.params.fluid.phi_min = Real(0.95);
  expect_refused(s, "fluid/phi_min", "0 < phi_min < phi_max < 1");
  s = checked_setup();
  s.params.fluid.n_dem = 0;
  expect_refused(s, "fluid/n_dem", ">= 1");
  s = checked_setup();
  s.params.fluid.fixed_porosity = 1;
  expect_refused(s, "fluid/porosity", "fixed_porosity");
  s = checked_setup();
  s.time.step = 10;
  expect_refused(s, "fluid/pressure", "continued run");
}

// A Chebyshev solve asking a residual below its round-off floor (FluidNumbers::chebyshev_floor)
// could only sweep to max_iter every step: a single-precision run refuses it in one line (the file
// itself stays readable)
// naming the floor and the ways out; the floor itself is accepted, and so is Jacobi (which
// settles on its fixed point). A double build's floor is ~1e-15: the default 1e-8 runs there.
// `check` throws one line naming in.bin, `section` and `words`.
template <class Check>
void expect_one_line_refusal(Check&& check, const std::string& section, const std::string& words) {
  try {
    check();
    ADD_FAILURE() << "accepted; expected an error naming " << section;
  } catch (const InputError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("in.bin: section '" + section + "'"), std::string::npos) << m;
    EXPECT_NE(m.find(words), std::string::npos) << m;
    EXPECT_EQ(m.find('\n'), std::string::npos) << m;
  }
}

void expect_floor_refused(const State& s, const std::string& words) {
  EXPECT_NO_THROW(validate_state(s, "in.bin"));  // the file stays readable (info, convert)
  expect_one_line_refusal([&] { check_chebyshev_floor(s, "in.bin"); }, "fluid/tolerance", words);
}

TEST(FluidSetup, ChebyshevToleranceBelowTheRoundOffFloorRefusedInSinglePrecision) {
  State s = checked_setup();
  s.params.fluid.solver = int32_t(FluidSolver::kChebyshev);
  s.params.fluid.tolerance = FluidParams{}.tolerance;  // the default, 1e-8
  const Real floor = fluid_numbers(s).chebyshev_floor;
  EXPECT_GT(floor, 4 * std::numeric_limits<Real>::epsilon());
  EXPECT_LT(floor, Real(1e-4));
  if (std::is_same_v<Real, float>) {
    expect_floor_refused(s, "below what Chebyshev sweeps reach in this single-precision build");
    expect_floor_refused(s, "fluid/solver 0 (Jacobi), or a double-precision build");
  } else {
    EXPECT_NO_THROW(check_chebyshev_floor(s, "in.bin"));
  }
  s.params.fluid.tolerance = floor;
  EXPECT_NO_THROW(check_chebyshev_floor(s, "in.bin"));
  s.params.fluid.tolerance = FluidParams{}.tolerance;
  s.params.fluid.solver = int32_t(FluidSolver::kJacobi);
  EXPECT_NO_THROW(check_chebyshev_floor(s, "in.bin"));
}

// The round-off floor of each solver: Jacobi's rounding of one update (b + six neighbour terms,
// times the inverse diagonal: eight roundings of at most eps/2 of max|p|) is 4 eps; Chebyshev's is
// that carried on by its extrapolation, 4 eps/(1 - r). round_off_floor is the chosen solver's.
TEST(FluidNumbers, RoundOffFloorOfEachSolver) {
  State s = fluid_test::porous_frame(3, 3, 10, 0.01, 0.3, 1e4);
  const Real eps = std::numeric_limits<Real>::epsilon();
  s.params.fluid.solver = int32_t(FluidSolver::kJacobi);
  FluidNumbers n = fluid_numbers(s);
  EXPECT_EQ(n.jacobi_floor, 4 * eps);
  EXPECT_EQ(n.round_off_floor, n.jacobi_floor);
  s.params.fluid.solver = int32_t(FluidSolver::kChebyshev);
  n = fluid_numbers(s);
  EXPECT_GT(n.chebyshev_floor, n.jacobi_floor);
  EXPECT_EQ(n.round_off_floor, n.chebyshev_floor);
}

// A solve stopped for want of convergence with fluid/tolerance below its round-off floor: no
// number of sweeps reaches it (measured in single precision: Jacobi stalls at scaled residuals of
// 1.6e-7 to 3.8e-7 with p_top from 3e3 to 7.7e6 Pa),
// so the one line names fluid/tolerance and the floor instead of fluid/max_iter. Above the floor
// the advice is as before.
std::string unconverged_stop(State s) {
  s.params.fluid.max_unconverged = 1;
  auto b = test::make_backend_of("cpu");
  b->upload(s);
  try {
    b->advance(3);
  } catch (const RunError& e) {
    return e.what();
  }
  return "";
}

// The porous frame solved by `solver` with 8 sweeps a step and fluid/tolerance a tenth of its
// round-off floor.
State below_the_floor(FluidSolver solver) {
  State s = fluid_test::porous_frame(3, 3, 10, 0.01, 0.3, 1e4);
  s.params.fluid.solver = int32_t(solver);
  s.params.fluid.max_iter = 8;
  s.params.fluid.tolerance = fluid_numbers(s).round_off_floor / 10;
  return s;
}

TEST(FluidSolve, AStopBelowTheRoundOffFloorNamesTheFloorAndFluidTolerance) {
  for (FluidSolver solver : {FluidSolver::kJacobi, FluidSolver::kChebyshev}) {
    State s = below_the_floor(solver);
    const Real floor = fluid_numbers(s).round_off_floor;
    std::string m = unconverged_stop(s);
    const std::string name = solver == FluidSolver::kJacobi ? "Jacobi" : "Chebyshev";
    EXPECT_NE(m.find("did not converge for 1 consecutive"), std::string::npos) << m;
    EXPECT_NE(m.find("after 8 " + name + " sweeps"), std::string::npos) << m;
    EXPECT_NE(m.find("fluid/tolerance is below the round-off floor of " + name + " sweeps"), std::string::npos) << m;
    std::ostringstream f;  // the floor rounded up to 3 significant digits
    f.precision(3);
    const double digit = std::pow(10.0, std::floor(std::log10(double(floor))) - 2);
    f << std::ceil(double(floor) / digit) * digit;
    EXPECT_NE(m.find("use fluid/tolerance >= " + f.str()), std::string::npos) << m;
    EXPECT_EQ(m.find("raise fluid/max_iter"), std::string::npos) << m;
    EXPECT_EQ(m.find('\n'), std::string::npos) << m;

    s.params.fluid.tolerance = 2 * floor;  // above it: more sweeps would do
    s.params.fluid.max_iter = 1;
    m = unconverged_stop(s);
    EXPECT_NE(m.find("did not converge for 1 consecutive"), std::string::npos) << m;
    EXPECT_NE(m.find("raise fluid/max_iter"), std::string::npos) << m;
    EXPECT_EQ(m.find("round-off floor"), std::string::npos) << m;
  }
}

// The floor that such a stop tells the user to reach is rounded up: copied into fluid/tolerance
// it is no longer below the floor, so the next stop (if any) gives the other advice.
TEST(FluidSolve, TheToleranceAStopBelowTheFloorAsksForIsAtOrAboveTheFloor) {
  for (FluidSolver solver : {FluidSolver::kJacobi, FluidSolver::kChebyshev}) {
    State s = below_the_floor(solver);
    const Real floor = fluid_numbers(s).round_off_floor;
    const std::string m = unconverged_stop(s);
    const std::string ask = "use fluid/tolerance >= ";
    const size_t at = m.find(ask);
    ASSERT_NE(at, std::string::npos) << m;
    const Real asked = Real(std::stod(m.substr(at + ask.size())));
    EXPECT_GE(asked, floor) << m;
    EXPECT_LE(asked, floor * Real(1.01)) << m;  // 3 significant digits
    s.params.fluid.tolerance = asked;
    const std::string again = unconverged_stop(s);
    EXPECT_NE(again.find("raise fluid/max_iter"), std::string::npos) << again;
    EXPECT_EQ(again.find("round-off floor"), std::string::npos) << again;
  }
}

// The README's settling box with water's viscosity (eta = 1e-3 Pa s): the run is refused in one
// line naming fluid/eta and the largest stable value, which is accepted, as is the seed's scaled
// viscosity; --force, or a porosity held fixed, runs it.
void expect_coupling_refused(const State& s, const std::string& words) {
  expect_one_line_refusal([&] { check_fluid_coupling(s, "in.bin", false); }, "fluid/eta", words);
}

TEST(FluidSetup, UnstableCouplingRefusedNamingTheLargestStableEta) {
  State s = test::empty_state({0, 0, 0}, v3(0.16, 0.16, 0.9), true);
  s.params.material.E = Real(7e8);
  s.params.material.rho_s = Real(2600);
  s.params.bottom_wall = 1;
  test::add_grain(s, v3(0.08, 0.08, 0.05), Real(0.0105));
  s.params.dt = Real(1.3e-6);
  s.time.t_end = 1, s.time.file_dt = Real(0.1);
  FluidParams& f = s.params.fluid;
  f.enabled = 1;
  f.nx = 7, f.ny = 7, f.nz = 15;
  f.eta = Real(1e-3), f.beta_f = Real(4.5e-10), f.k_c = Real(3.5e-13), f.rho_f = Real(1000);
  EXPECT_NO_THROW(validate_state(s, "in.bin"));  // a well-formed file (tillsim info reads it)
  expect_coupling_refused(s, "the largest stable fluid/eta is ");
  const FluidCoupling c = fluid_coupling(s, fluid_coupling_porosity(f));
  EXPECT_GT(c.number, 10 * kFluidCouplingLimit);
  EXPECT_NO_THROW(check_fluid_coupling(s, "in.bin", true));  // --force
  f.eta = Real(0.999) * c.eta_max;                           // (the message rounds the limit down)
  EXPECT_NO_THROW(check_fluid_coupling(s, "in.bin", false));
  f.eta = Real(1.01) * c.eta_max;
  expect_coupling_refused(s, "coupling number");
  f.eta = Real(2.08e-7);  // the seed's scaled viscosity (README)
  EXPECT_NO_THROW(check_fluid_coupling(s, "in.bin", false));
  f.eta = Real(1e-3), f.fixed_porosity = 1;  // a rigid porous frame
  EXPECT_NO_THROW(check_fluid_coupling(s, "in.bin", false));
}

// The coupling's limit on a lattice of one free grain per fluid cell (at the centres, no contacts,
// no gravity) whose grains move along x in alternate columns (5 of them, periodic: an even count
// would be the odd-even pattern the centred gradient does not see): the kinetic energy only
// decays at the largest stable eta, and grows tenfold within 2000 steps at 2.5 times it, with no
// source of energy: the instability the limit guards against. Porosity 0.65, cells of 0.0229 m.
TEST(FluidCoupling, EnergyGrowsAboveTheLimitAndNotBelow) {
  const int n = 5;
  const double h = 0.16 / 7;
  State s = test::empty_state({0, 0, 0}, v3(n * h, n * h, n * h), true);
  s.params.material.E = Real(7e8);
  s.params.material.rho_s = Real(2600);
  s.params.bottom_wall = 1;
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i)
        test::add_grain(s, v3((i + 0.5) * h, (j + 0.5) * h, (k + 0.5) * h), Real(0.01),
                        v3(i % 2 ? -0.01 : 0.01, 0, 0));
  s.params.dt = Real(1.3e-6);
  s.time.t_end = 1, s.time.file_dt = 1;
  FluidParams& f = s.params.fluid;
  f.enabled = 1;
  f.nx = f.ny = f.nz = n;
  f.eta = Real(1e-3), f.beta_f = Real(4.5e-10), f.k_c = Real(3.5e-13), f.rho_f = Real(1000);
  const Real phi = 1 - Real(4.0 / 3.0 * M_PI * 1e-6 / (h * h * h));  // one grain per cell
  const Real eta_max = fluid_coupling(s, phi).eta_max;
  const Real e0 = test::kinetic_energy(s);
  BackendOptions one_thread;
  one_thread.threads = 1;
  auto energy_after = [&](double factor) {
    f.eta = Real(factor) * eta_max;
    auto b = make_backend("cpu", one_thread);
    return test::kinetic_energy(test::run(*b, s, 2000)) / e0;
  };
  EXPECT_LT(energy_after(1.0), 1.0);   // (0.60: the drag's first decay; 1.5 times the limit gives 1.8)
  EXPECT_GT(energy_after(2.5), 10.0);  // (about 1200)
}

TEST(FluidFormat, RoundTripAndOldFilesStayReadable) {
  const State s = fluid_test::coupled_packing();
  const State run = test::run_cpu(s, 9);
  const std::string path = ::testing::TempDir() + "/fluid_roundtrip.bin";
  write_state(run, path);
  // (unvalidated: the settling packing overlaps on purpose; this checks the bytes, not the setup)
  const State back = read_state_unvalidated(path);
  EXPECT_EQ(back.params.fluid.enabled, 1);
  EXPECT_EQ(back.params.fluid.nz, 4);
  EXPECT_EQ(back.params.fluid.n_dem, 3);
  EXPECT_EQ(back.params.fluid.grad_x, run.params.fluid.grad_x);
  EXPECT_EQ(back.params.fluid.p_top_freq, run.params.fluid.p_top_freq);
  EXPECT_EQ(back.fluid.p, run.fluid.p);
  EXPECT_EQ(back.fluid.phi, run.fluid.phi);
  EXPECT_EQ(back.fluid.dphi_dt, run.fluid.dphi_dt);
  EXPECT_EQ(back.fluid.k, run.fluid.k);
  EXPECT_EQ(back.fluid.vz, run.fluid.vz);
  EXPECT_EQ(back.fluid.grain_fx, run.fluid.grain_fx);
  // Continuing from the file equals continuing in memory.
  const State a = test::run_cpu(run, 12), b = test::run_cpu(back, 12);
  EXPECT_EQ(a.fluid.p, b.fluid.p);
  EXPECT_EQ(a.grains.x, b.grains.x);
  // A dry file has no fluid/ sections and reads with the fluid disabled.
  State dry = s;
  dry.params.fluid = FluidParams{};
  dry.fluid = FluidState{};
  write_state(dry, path);
  for (const Section& sec : read_sections(path)) EXPECT_NE(sec.name.rfind("fluid/", 0), 0u) << sec.name;
  EXPECT_EQ(read_state_unvalidated(path).params.fluid.enabled, 0);
  std::remove(path.c_str());
}

TEST(FluidInfo, ShowsSettingsAndDerivedNumbers) {
  State s = checked_setup();
  std::ostringstream o;
  print_info(s, "in.bin", o);
  const std::string t = o.str();
  EXPECT_NE(t.find("fluid grid"), std::string::npos) << t;
  EXPECT_NE(t.find("diffusivity"), std::string::npos) << t;
  EXPECT_NE(t.find("explicit"), std::string::npos) << t;
  EXPECT_NE(t.find("Jacobi"), std::string::npos) << t;
  const FluidNumbers n = fluid_numbers(s);
  EXPECT_GT(n.diffusivity, 0);
  EXPECT_NEAR(double(n.explicit_dt), double(n.h_min * n.h_min / (6 * n.diffusivity)), 1e-15);
  EXPECT_GT(n.jacobi_rho, 0);
  EXPECT_LT(n.jacobi_rho, 1);
  // Chebyshev: named, with the expected factor r = rho/(1 + sqrt(1 - rho^2)) of its row-sum bound.
  // (This 4-layer grid at D dt/h^2 ~ 450 is a case where the bound is loose: the Dirichlet top
  // makes most of Jacobi's spectral gap, and the estimates give Chebyshev no advantage.)
  EXPECT_NE(t.find("fluid solver   Jacobi every"), std::string::npos) << t;
  s.params.fluid.solver = int32_t(FluidSolver::kChebyshev);
  std::ostringstream oc;
  print_info(s, "in.bin", oc);
  EXPECT_NE(oc.str().find("Chebyshev-accelerated Jacobi"), std::string::npos) << oc.str();
  const FluidNumbers c = fluid_numbers(s);
  EXPECT_GE(c.chebyshev_rho, c.jacobi_rho);  // the bound is an upper bound of the estimate
  EXPECT_NEAR(double(c.chebyshev_factor),
              double(c.chebyshev_rho / (1 + std::sqrt(1 - c.chebyshev_rho * c.chebyshev_rho))), 1e-15);
  EXPECT_EQ(c.sweeps, c.chebyshev_sweeps);
  EXPECT_EQ(n.sweeps, n.jacobi_sweeps);
  // A huge fluid step is stiff: warned.
  s.params.dt = Real(1e3);
  EXPECT_NE(fluid_stiffness_warning(s).find("stiff"), std::string::npos);
  s.params.dt = Real(1e-9);
  EXPECT_EQ(fluid_stiffness_warning(s), "");
}

}  // namespace
}  // namespace tillsim
