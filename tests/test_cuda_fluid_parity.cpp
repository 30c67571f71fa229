// CPU-GPU parity of the pore-pressure stage, run on a real GPU (every case skips
// without one): pressure, porosity fields and fluid forces after upload, one and many coupled
// steps; the same Jacobi sweep counts and the same non-convergence error; bitwise reproducible GPU
// runs with the fluid on. The verification cases themselves (Terzaghi, steady state, lattice
// porosity, seepage, non-convergence, restart) run on both backends in test_fluid.cpp.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <string>
#include <vector>

#include "backend_spec.h"
#include "fluid_conformance.h"
#include "gpu_test_support.h"
#include "state_compare.h"
#include "test_support.h"
#include "tillsim/error.h"
#if defined(TILLSIM_HAVE_CUDA)
#include "cuda_backend.h"

#endif

namespace tillsim::test {
namespace {

// The one-grain-per-thread contact gather sums a grain's contacts in the CPU's order; parity to
// round-off is asked of it (other gathers are covered by test_cuda_parity).
BackendOptions thread_gather() { return gather_options("thread"); }

// The CUDA backend on device 0 (default options: the automatic choices).
std::unique_ptr<Backend> gpu(const BackendOptions& o = {}) { return make_backend("cuda", o); }

// `base` with the fluid solve `mode` (a --fluid-solve name) forced.
BackendOptions with_fluid_solve(BackendOptions base, const std::string& mode) {
  base.fluid_solve = parse_fluid_solve(mode);
  return base;
}

double max_abs(const std::vector<Real>& a) {
  double m = 0;
  for (Real v : a) m = std::max(m, std::fabs(double(v)));
  return m;
}

// Largest |a_i - b_i| over a group of fields relative to `scale` (default: the largest |a_i|).
double group_error(const std::vector<const std::vector<Real>*>& a, const std::vector<const std::vector<Real>*>& b,
                   double scale = -1) {
  double s = 0, err = 0;
  for (size_t f = 0; f < a.size(); ++f) {
    s = std::max(s, max_abs(*a[f]));
    EXPECT_EQ(a[f]->size(), b[f]->size());
    for (size_t i = 0; i < std::min(a[f]->size(), b[f]->size()); ++i)
      err = std::max(err, std::fabs(double((*a[f])[i]) - double((*b[f])[i])));
  }
  if (scale >= 0) s = scale;
  return s > 0 ? err / s : err;
}

// Fluid fields and forces of a CPU and a GPU state agree to `tol` (relative to each group's
// largest value; dphi/dt in units of the porosity change over one fluid step).
void expect_fluid_close(const State& c, const State& g, double tol, const std::string& when) {
  const FluidState &a = c.fluid, &b = g.fluid;
  ASSERT_EQ(a.p.size(), b.p.size()) << when;
  ASSERT_FALSE(a.p.empty()) << when << ": no fluid arrays downloaded";
  const double dt_f = double(c.params.fluid.n_dem) * double(c.params.dt);
  const double e_p = group_error({&a.p}, {&b.p});
  const double e_phi = group_error({&a.phi}, {&b.phi});
  const double e_dphi = group_error({&a.dphi_dt}, {&b.dphi_dt}, max_abs(a.phi) / dt_f);
  const double e_k = group_error({&a.k}, {&b.k});
  const double e_v = group_error({&a.vx, &a.vy, &a.vz}, {&b.vx, &b.vy, &b.vz});
  const double e_ff = group_error({&a.grain_fx, &a.grain_fy, &a.grain_fz}, {&b.grain_fx, &b.grain_fy, &b.grain_fz});
  const double e_f =
      group_error({&c.grains.fx, &c.grains.fy, &c.grains.fz}, {&g.grains.fx, &g.grains.fy, &g.grains.fz});
  const double e_x = group_error({&c.grains.x, &c.grains.y, &c.grains.z}, {&g.grains.x, &g.grains.y, &g.grains.z});
  const bool bits = a.p == b.p && a.phi == b.phi && a.grain_fz == b.grain_fz && c.grains.fz == g.grains.fz;
  std::cout << "[fluid parity " << when << "] relative max error: p " << e_p << ", phi " << e_phi << ", dphi/dt "
            << e_dphi << ", k " << e_k << ", vbar " << e_v << ", fluid force " << e_ff << ", total force " << e_f
            << ", position " << e_x << (bits ? " (p, phi, forces bit-identical)" : "") << " (tolerance " << tol
            << ")\n";
  EXPECT_LE(e_p, tol) << when << ": pressure";
  EXPECT_LE(e_phi, tol) << when << ": porosity";
  EXPECT_LE(e_dphi, tol) << when << ": dphi/dt";
  EXPECT_LE(e_k, tol) << when << ": permeability";
  EXPECT_LE(e_v, tol) << when << ": mean grain velocity";
  EXPECT_LE(e_ff, tol) << when << ": fluid force per grain";
  EXPECT_LE(e_f, tol) << when << ": total force per grain";
  EXPECT_LE(e_x, tol) << when << ": positions";
  EXPECT_EQ(c.fluid.unconverged, g.fluid.unconverged) << when;
  EXPECT_EQ(c.time.step, g.time.step) << when;
}

struct Pair {
  State cpu, gpu;
  BackendStatus st_cpu, st_gpu;
};

// The CPU and the GPU (thread gather) from the same state.
Pair run_both(const State& s, int64_t steps) {
  Pair r;
  auto c = make_backend("cpu");
  r.cpu = run(*c, s, steps);
  r.st_cpu = c->status();
  auto g = gpu(thread_gather());
  r.gpu = run(*g, s, steps);
  r.st_gpu = g->status();
  return r;
}

void expect_same_solver_history(const Pair& r, const std::string& when, bool exact_sweeps) {
  std::cout << "[fluid parity " << when << "] fluid steps cpu " << r.st_cpu.fluid_steps << " gpu "
            << r.st_gpu.fluid_steps << ", last sweeps cpu " << r.st_cpu.fluid_iterations << " gpu "
            << r.st_gpu.fluid_iterations << ", last residual cpu " << double(r.st_cpu.fluid_residual) << " gpu "
            << double(r.st_gpu.fluid_residual) << "\n";
  EXPECT_EQ(r.st_cpu.fluid_steps, r.st_gpu.fluid_steps) << when;
  EXPECT_EQ(r.st_cpu.fluid_unconverged_total, r.st_gpu.fluid_unconverged_total) << when;
  EXPECT_EQ(r.st_cpu.fluid_unconverged_run, r.st_gpu.fluid_unconverged_run) << when;
  if (exact_sweeps) {
    EXPECT_EQ(r.st_cpu.fluid_iterations, r.st_gpu.fluid_iterations) << when << ": Jacobi sweeps";
  }
}

// The coupled settling packing of the conformance suite (porosity from the grains, dphi/dt, vbar,
// imposed gradient, stress-controlled top wall holding the Dirichlet layer). smooth: no sinusoidal
// wall stress or top pressure, whose sin() may differ in the last bit between host and device.
State coupled(int32_t n_dem, bool smooth) {
  State s = fluid_test::coupled_packing();
  s.params.fluid.n_dem = n_dem;
  if (smooth) {
    s.params.fluid.p_top_amp = 0;
    s.params.top.sigma_amp = 0;
  }
  return s;
}

TEST(CudaFluidParity, CoupledPackingAfterUploadAndOneStep) {
  TILLSIM_REQUIRE_GPU();
  for (int32_t n_dem : {1, 3})
    for (FluidSolver solver : {FluidSolver::kJacobi, FluidSolver::kChebyshev}) {
      State s = coupled(n_dem, true);
      s.params.fluid.solver = int32_t(solver);
      const std::string tag = "n_dem " + std::to_string(n_dem) + ", " + fluid_solver_name(solver);
      const Pair up = run_both(s, 0);  // priming at step 0: porosity of the packing, forces F(0)
      expect_fluid_close(up.cpu, up.gpu, kRoundOff, tag + ", after upload");
      const Pair one = run_both(s, n_dem);  // one grain step (n_dem 1) or one full fluid period
      expect_fluid_close(one.cpu, one.gpu, kRoundOff, tag + ", after one fluid step");
      expect_same_solver_history(one, tag + ", one fluid step", true);
      EXPECT_EQ(one.st_gpu.fluid_steps, 1) << tag;
      EXPECT_GT(one.st_gpu.fluid_iterations, 0) << tag;
    }
}

TEST(CudaFluidParity, CoupledPackingAfterManySteps) {
  TILLSIM_REQUIRE_GPU();
  {
    // No transcendental boundary values: only the wall-force sum (serial on the CPU, a CUB tree on
    // the GPU) rounds differently, and 60 coupled steps of contact dynamics amplify that little.
    const State s = coupled(3, true);
    const Pair r = run_both(s, 60);
    expect_fluid_close(r.cpu, r.gpu, 1e4 * kRoundOff, "smooth, 60 steps");
    expect_same_solver_history(r, "smooth, 60 steps", false);
    EXPECT_EQ(r.st_gpu.fluid_steps, 20);
  }
  {
    // Sinusoidal top pressure and wall stress (sin on host vs device: last-bit differences that the
    // contact dynamics amplifies over 150 steps; the fluid fields stay close).
    const State s = coupled(1, false);
    const Pair r = run_both(s, 150);
    expect_fluid_close(r.cpu, r.gpu, sizeof(Real) == 8 ? 1e-7 : 1e-2, "sinusoidal, 150 steps");
    expect_same_solver_history(r, "sinusoidal, 150 steps", false);
    EXPECT_EQ(r.st_gpu.fluid_steps, 150);
  }
}

// A rigid porous frame (fixed porosity, layered) with a sinusoidal top pressure and an imposed
// gradient: the fluid alone, 200 steps, sweep counts equal step by step (both solvers).
class CudaFluidSolverParity : public ::testing::TestWithParam<FluidSolver> {};
TEST_P(CudaFluidSolverParity, RigidFrameManyStepsAndSweepCounts) {
  TILLSIM_REQUIRE_GPU();
  State s = fluid_test::porous_frame(6, 5, 12, 0.01, 0.3, 2e3);
  for (int k = 0; k < 12; ++k)
    for (int c = 0; c < 30; ++c) s.fluid.phi[size_t(k) * 30 + size_t(c)] = Real(0.25 + 0.02 * ((k * 7) % 9));
  FluidParams& f = s.params.fluid;
  f.p_top = Real(100);
  f.p_top_amp = Real(50);
  f.p_top_freq = Real(20);
  f.grad_x = Real(150);
  f.grad_y = Real(-80);
  f.tolerance = Real(1e-11);
  f.solver = int32_t(GetParam());
  s.params.dt = Real(2.0 * 1e-4 / double(fluid_test::diffusivity(s, Real(0.3))));
  auto c = make_backend("cpu");
  auto g = gpu();
  c->upload(s);
  g->upload(s);
  for (int chunk = 0; chunk < 20; ++chunk) {
    c->advance(10);
    g->advance(10);
    const BackendStatus a = c->status(), b = g->status();
    EXPECT_EQ(a.fluid_iterations, b.fluid_iterations) << "after " << (chunk + 1) * 10 << " steps";
    EXPECT_EQ(a.fluid_steps, b.fluid_steps);
  }
  State oc = s, og = s;
  c->download(oc);
  g->download(og);
  expect_fluid_close(oc, og, kRoundOff, "rigid frame, 200 steps");
  EXPECT_EQ(c->status().fluid_unconverged_total, g->status().fluid_unconverged_total);
}
// The same layered frame under a fixed top wall between cell centres: the drained face 0.3 h above
// the centres of the last solved layer (within its cell) and 0.8 h (within the Dirichlet cell, whose
// permeability enters the face). Bit-identical rows, so the same sweeps and fields to round-off.
TEST_P(CudaFluidSolverParity, RigidFrameUnderATopWallBetweenCellCentres) {
  TILLSIM_REQUIRE_GPU();
  for (double gap : {0.3, 0.8}) {
    State s = fluid_test::porous_frame(6, 5, 12, 0.01, 0.3, 2e3);
    for (int k = 0; k < 12; ++k)
      for (int c = 0; c < 30; ++c) s.fluid.phi[size_t(k) * 30 + size_t(c)] = Real(0.25 + 0.02 * ((k * 7) % 9));
    s.params.top.mode = int32_t(TopWallMode::kFixed);
    s.params.top.z = Real((8.5 + gap) * 0.01);  // layers 0..8 solved, 9..11 Dirichlet
    FluidParams& f = s.params.fluid;
    f.p_top = Real(100);
    f.grad_x = Real(150);
    f.tolerance = Real(1e-11);
    f.solver = int32_t(GetParam());
    s.params.dt = Real(2.0 * 1e-4 / double(fluid_test::diffusivity(s, Real(0.3))));
    const std::string tag = "under a wall, face " + std::to_string(gap) + " h above the last centres";
    auto c = make_backend("cpu");
    auto g = gpu();
    c->upload(s);
    g->upload(s);
    for (int chunk = 0; chunk < 10; ++chunk) {
      c->advance(10);
      g->advance(10);
      EXPECT_EQ(c->status().fluid_iterations, g->status().fluid_iterations) << tag << ", " << (chunk + 1) * 10;
    }
    State oc = s, og = s;
    c->download(oc);
    g->download(og);
    expect_fluid_close(oc, og, kRoundOff, tag);
    EXPECT_EQ(fluid_drained_face(make_fluid_grid(s.params), s.params.top).layer, 9) << tag;
  }
}
INSTANTIATE_TEST_SUITE_P(Solvers, CudaFluidSolverParity,
                         ::testing::Values(FluidSolver::kJacobi, FluidSolver::kChebyshev),
                         [](const auto& param_info) { return std::string(fluid_solver_name(param_info.param)); });

// max_iter too small: the same counts after each advance and the same RunError text.
TEST(CudaFluidParity, NonConvergenceCountsAndMessageMatchTheCpu) {
  TILLSIM_REQUIRE_GPU();
  State s = fluid_test::porous_frame(3, 3, 10, 0.01, 0.3, 1e4);
  s.params.fluid.max_iter = 6;  // not a multiple of the check cadence: the last sweep is checked
  s.params.fluid.max_unconverged = 4;
  s.params.dt = Real(0.5 * 1e-4 / double(fluid_test::diffusivity(s, Real(0.3))));
  auto messages = [&](Backend& b, std::vector<BackendStatus>& st) {
    b.upload(s);
    try {
      for (int k = 0; k < 6; ++k) {
        b.advance(1);
        st.push_back(b.status());
      }
    } catch (const RunError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  auto c = make_backend("cpu");
  auto g = gpu();
  std::vector<BackendStatus> sc, sg;
  const std::string mc = messages(*c, sc), mg = messages(*g, sg);
  std::cout << "[fluid parity] cpu: " << mc << "\n[fluid parity] gpu: " << mg << "\n";
  EXPECT_FALSE(mg.empty()) << "the GPU run did not stop";
  EXPECT_EQ(mc, mg);
  ASSERT_EQ(sc.size(), sg.size());
  for (size_t k = 0; k < sc.size(); ++k) {
    EXPECT_EQ(sc[k].fluid_unconverged_total, sg[k].fluid_unconverged_total) << k;
    EXPECT_EQ(sc[k].fluid_unconverged_run, sg[k].fluid_unconverged_run) << k;
    EXPECT_EQ(sg[k].fluid_iterations, 6) << k;
    EXPECT_EQ(sc[k].fluid_residual, sg[k].fluid_residual) << k;
  }
}

// Two GPU states, bit for bit, fluid included (state_compare.h).
void expect_identical(const State& a, const State& b, const std::string& what) { expect_states_equal(a, b, what); }

// The one-block solve of small grids (--fluid-solve shared or block; auto: shared
// where the grid fits one block's shared memory, else block below 8192 cells) and the batches of
// sweep/check kernels give the same bits and sweep counts, for both solvers.
TEST(CudaFluidSolvePaths, OneBlockSolveEqualsSweepKernels) {
  TILLSIM_REQUIRE_GPU();
  for (FluidSolver solver : {FluidSolver::kJacobi, FluidSolver::kChebyshev}) {
    State s = coupled(2, false);
    s.params.fluid.solver = int32_t(solver);
    const char* mode[3] = {"sweeps", "block", "shared"};
    State out[3];
    BackendStatus st[3];
    for (int m = 0; m < 3; ++m) {
      auto g = gpu(with_fluid_solve(thread_gather(), mode[m]));
      out[m] = run(*g, s, 40);
      st[m] = g->status();
    }
    const std::string tag = fluid_solver_name(solver);
    std::cout << "[solve paths " << tag << "] last sweeps: sweeps " << st[0].fluid_iterations << " block "
              << st[1].fluid_iterations << " shared " << st[2].fluid_iterations << "\n";
    for (int m = 1; m < 3; ++m) {
      expect_identical(out[m], out[0], tag + ": " + mode[m] + " vs sweeps");
      EXPECT_EQ(st[m].fluid_iterations, st[0].fluid_iterations) << tag << " " << mode[m];
      EXPECT_EQ(st[m].fluid_residual, st[0].fluid_residual) << tag << " " << mode[m];
      EXPECT_EQ(st[m].fluid_steps, 20) << tag << " " << mode[m];
    }
  }
}

namespace {
// A rigid frame of nx x ny x nz cells; no transcendental boundary values: CPU and every GPU path in
// `modes` agree bit for bit, sweep counts too. Then unconverged steps with max_iter 7 and 1 (odd
// sweep counts: the result buffer flips).
void frame_paths_equal_the_cpu(int nx, int ny, int nz, std::initializer_list<const char*> modes) {
  for (FluidSolver solver : {FluidSolver::kJacobi, FluidSolver::kChebyshev})
    for (int32_t max_iter : {100000, 7, 1}) {
      State s = fluid_test::porous_frame(nx, ny, nz, 0.01, 0.3, 2e3);
      for (size_t c = 0; c < s.fluid.phi.size(); ++c) s.fluid.phi[c] = Real(0.25 + 0.02 * double((c * 7) % 9));
      FluidParams& f = s.params.fluid;
      f.p_top = Real(100);
      f.grad_x = Real(150);
      f.tolerance = Real(1e-11);
      f.solver = int32_t(solver);
      f.max_iter = max_iter;
      f.max_unconverged = 1000;
      s.params.dt = Real(5.0 * 1e-4 / double(fluid_test::diffusivity(s, Real(0.3))));
      const std::string tag = std::to_string(nx * ny * nz) + " cells, " + fluid_solver_name(solver) + ", max_iter " +
                              std::to_string(max_iter);
      auto c = make_backend("cpu");
      const State oc = run(*c, s, 5);
      const BackendStatus sc = c->status();
      for (const char* mode : modes) {
        auto g = gpu(with_fluid_solve({}, mode));
        const State og = run(*g, s, 5);
        const BackendStatus sg = g->status();
        EXPECT_TRUE(same_bits(oc.fluid.p, og.fluid.p)) << tag << ", " << mode << ": pressure bits";
        EXPECT_EQ(sc.fluid_iterations, sg.fluid_iterations) << tag << ", " << mode;
        EXPECT_EQ(sc.fluid_unconverged_total, sg.fluid_unconverged_total) << tag << ", " << mode;
        std::cout << "[frame " << tag << ", " << mode << "] sweeps cpu " << sc.fluid_iterations << " gpu "
                  << sg.fluid_iterations << ", unconverged " << sg.fluid_unconverged_total << "\n";
      }
    }
}
}  // namespace

// 16 x 16 x 20 = 5120 cells: several cells per thread in the one-block solve, and 20 blocks in
// the sweep kernels (cross-block omega slots and check reduction).
TEST(CudaFluidSolvePaths, LargeGridBothPathsEqualTheCpuBitForBit) {
  TILLSIM_REQUIRE_GPU();
  frame_paths_equal_the_cpu(16, 16, 20, {"block", "sweeps", "auto"});
}

// 16 x 16 x 12 = 3072 cells (7 x 3072 Reals = 172 KB in double: fits an H100's 227 KB of shared
// memory per block): three cells per thread, the sweeps on the shared-memory copies.
TEST(CudaFluidSolvePaths, SharedMemorySolveEqualsTheCpuBitForBit) {
  TILLSIM_REQUIRE_GPU();
  frame_paths_equal_the_cpu(16, 16, 12, {"shared", "auto"});
}

// Forcing the shared-memory solve on a grid that does not fit is a clear error, not a bad launch.
TEST(CudaFluidSolvePaths, SharedSolveOnATooLargeGridIsAnError) {
  TILLSIM_REQUIRE_GPU();
  State s = fluid_test::porous_frame(40, 40, 40, 0.01, 0.3, 2e3);  // 64,000 cells: 3.6 MB in double
  auto g = gpu(with_fluid_solve({}, "shared"));
  try {
    g->upload(s);
    FAIL() << "expected a RunError";
  } catch (const RunError& e) {
    EXPECT_NE(std::string(e.what()).find("--fluid-solve shared"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("64000 cells"), std::string::npos) << e.what();
  }
}

TEST(CudaFluidDeterminism, TwoGpuRunsWithTheFluidGiveIdenticalBits) {
  TILLSIM_REQUIRE_GPU();
  const State s = coupled(3, false);
  const State a = run(*gpu(), s, 90);
  const State b = run(*gpu(), s, 90);
  expect_identical(a, b, "two backends");
  auto one = gpu();
  const State c = run(*one, s, 90);
  const State d = run(*one, s, 90);
  expect_identical(a, c, "first and reused backend");
  expect_identical(c, d, "reused backend");
  EXPECT_EQ(one->status().fluid_steps, 30);
  // The fluid did something.
  double dmax = 0;
  for (Real v : a.fluid.dphi_dt) dmax = std::max(dmax, std::fabs(double(v)));
  EXPECT_GT(dmax, 0.0);
}

// Download, upload into a fresh backend, continue: bit-identical to the uninterrupted GPU run
// (at a step that is not a multiple of n_dem).
TEST(CudaFluidDeterminism, RestartFromADownloadIsExact) {
  TILLSIM_REQUIRE_GPU();
  const State s = coupled(3, false);
  auto first = gpu();
  const State mid = run(*first, s, 37);
  auto second = gpu();
  second->upload(mid);
  State back = mid;
  second->download(back);
  expect_identical(mid, back, "upload then download");
  first->advance(41);
  second->advance(41);
  State u = mid, r = mid;
  first->download(u);
  second->download(r);
  expect_identical(u, r, "restart from a download");
}

}  // namespace
}  // namespace tillsim::test
