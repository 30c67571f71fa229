#include "tillsim/bench.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <random>
#include <vector>

#include "tillsim/backend.h"
#include "tillsim/fluid.h"
#include "tillsim/error.h"
#include "tillsim/physics/contact_law.h"
#include "tillsim/physics/integrator.h"
#include "tillsim/state.h"
#if defined(TILLSIM_HAVE_CUDA)
#include "cuda_backend.h"
#endif

namespace tillsim {
namespace {

// nx * ny * nz >= n with nx = ny and nz about nx: a cube-like lattice.
void lattice_shape(uint64_t n, int64_t& nx, int64_t& nz) {
  nz = std::max<int64_t>(4, int64_t(std::llround(std::cbrt(double(std::max<uint64_t>(n, 64))))));
  nx = std::max<int64_t>(4, int64_t(std::ceil(std::sqrt(double(n) / double(nz)))));
}

// The fluid grid of the bench: cells of about cell_d grain diameters covering the domain box.
void add_fluid(State& s, double cell_d, int32_t every, const std::string& solver) {
  FluidParams& f = s.params.fluid;
  const Real d = Real(0.02);
  const Real h = Real(cell_d) * d;
  auto cells = [&](Real len) { return std::max<int32_t>(3, int32_t(std::llround(double(len / h)))); };
  f.enabled = 1;
  f.nx = cells(s.params.domain.length.x);
  f.ny = cells(s.params.domain.length.y);
  f.nz = cells(s.params.domain.length.z);
  f.eta = Real(2.08e-7);
  f.beta_f = Real(4.5e-10);
  f.k_c = Real(3.5e-13);
  f.n_dem = every;
  const bool jacobi = solver == fluid_solver_name(FluidSolver::kJacobi);
  if (!jacobi && solver != fluid_solver_name(FluidSolver::kChebyshev))
    throw InputError("bench --fluid-solver '" + solver + "': use chebyshev or jacobi");
  f.solver = int32_t(jacobi ? FluidSolver::kJacobi : FluidSolver::kChebyshev);
  // The bench's own setup: a tolerance its Chebyshev sweeps reach in this precision (the default
  // 1e-8 is below their round-off floor in single precision, far above it in double).
  if (!jacobi) f.tolerance = std::max(f.tolerance, fluid_numbers(s).chebyshev_floor);
}

State bench_packing(uint64_t n_target, int32_t max_contacts) {
  int64_t nx = 0, nz = 0;
  lattice_shape(n_target, nx, nz);
  const int64_t ny = nx;
  const Real r = Real(0.01);
  const Real a = Real(0.995) * 2 * r;  // lattice spacing: 0.5 % overlap along the axes
  const Real jitter = Real(0.001) * 2 * r;
  State s;
  SimParams& p = s.params;
  p.domain.origin = {0, 0, 0};
  const Real z_top = Real(0.995) * r + Real(nz - 1) * a + Real(0.995) * r;
  p.domain.length = {Real(nx) * a, Real(ny) * a, z_top + 2 * r};
  p.domain.periodic_x = p.domain.periodic_y = 1;
  p.bottom_wall = 1;
  p.top.mode = int32_t(TopWallMode::kFixed);
  p.top.z = z_top;
  p.max_contacts = max_contacts;
  std::mt19937_64 rng(12345);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const int64_t n = nx * ny * nz;
  s.grains.resize(size_t(n));
  GrainArrays& g = s.grains;
  size_t i = 0;
  for (int64_t k = 0; k < nz; ++k)
    for (int64_t j = 0; j < ny; ++j)
      for (int64_t l = 0; l < nx; ++l, ++i) {
        g.x[i] = (Real(l) + Real(0.5)) * a + jitter * Real(u(rng));
        g.y[i] = (Real(j) + Real(0.5)) * a + jitter * Real(u(rng));
        g.z[i] = Real(0.995) * r + Real(k) * a + jitter * Real(u(rng));
        g.radius[i] = r * Real(1 + 0.001 * u(rng));
        g.flags[i] = kFlagFree;
      }
  s.history.clear_for(g.size());
  const Real m = grain_mass(r * Real(0.999), p.material.rho_s);
  const Real kmax = contact_stiffness(p.material.E, r * Real(1.001), r * Real(1.001));
  p.dt = Real(0.07) * std::sqrt(m / kmax);
  s.time.t_end = 1e9;
  s.name = "bench";
  return s;
}

// Steps of each copy's turn in an ensemble: the run's chunk between checks (src/run/run.cpp).
constexpr int64_t kEnsembleChunk = 200;

// Whether every grain field of a and b holds the same bits.
bool same_grains(const GrainArrays& a, const GrainArrays& b) {
  bool same = true;
  for_each_grain_field_pair(a, b, [&](const auto&, const auto& x, const auto& y) {
    same = same && x.size() == y.size() && (x.empty() || std::memcmp(x.data(), y.data(), x.size() * sizeof(x[0])) == 0);
  });
  return same;
}

// The figures of `copies` copies of packing s, each on its own backend, advanced in turn in
// chunks as the members of an ensemble are (Ensemble), after the same untimed steps as the
// single copy; each copy must end in the single copy's state `single` (grains, bit for bit).
struct EnsembleFigures {
  double us_per_step = 0;        // wall-clock us for every copy to advance one step
  double grain_steps_per_s = 0;  // all copies together
};

EnsembleFigures time_copies(const BenchOptions& opt, const State& s, const State& single) {
  std::vector<std::unique_ptr<Backend>> copies;
  for (int32_t i = 0; i < opt.copies; ++i) {
    copies.push_back(make_backend(opt.backend, opt.backend_options));
    copies.back()->upload(s);
    copies.back()->advance(opt.warmup);
    copies.back()->advance(opt.steps);
    (void)copies.back()->status();
  }
  const auto t0 = std::chrono::steady_clock::now();
  for (int64_t done = 0; done < opt.steps;) {
    const int64_t k = std::min(kEnsembleChunk, opt.steps - done);
    for (auto& b : copies) b->advance(k);
    done += k;
  }
  for (auto& b : copies) (void)b->status();
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  State end = s;
  for (size_t i = 0; i < copies.size(); ++i) {
    copies[i]->download(end);
    if (!same_grains(end.grains, single.grains))
      throw RunError("bench --copies: copy " + std::to_string(i + 1) + " of " + std::to_string(copies.size()) +
                     " ended in another state than the copy run alone: backends in one process are not independent");
  }
  EnsembleFigures f;
  f.us_per_step = 1e6 * seconds / double(opt.steps);
  f.grain_steps_per_s = double(copies.size()) * double(s.grains.size()) * double(opt.steps) / seconds;
  return f;
}

}  // namespace

int run_bench(const BenchOptions& opt, std::ostream& out) {
  if (opt.grains < 64) throw InputError("bench needs at least 64 grains");
  if (opt.steps < 1 || opt.warmup < 0) throw InputError("bench needs steps >= 1 and warmup >= 0");
  if (opt.copies < 1) throw InputError("bench --copies must be >= 1");
  if (opt.fluid && (opt.fluid_cell < 1.0 || opt.fluid_every < 1))
    throw InputError("bench --fluid-cell must be >= 1 grain diameter and --fluid-every >= 1");
  State s = bench_packing(opt.grains, opt.max_contacts);
  if (opt.fluid) add_fluid(s, opt.fluid_cell, opt.fluid_every, opt.fluid_solver);
  const uint64_t n = s.grains.size();
  auto backend = make_backend(opt.backend, opt.backend_options);
  if (s.params.fluid.enabled && !backend->supports_fluid())
    throw RunError("bench --fluid: the " + backend->name() + " backend has no pore-pressure stage: use --backend cpu");
  out << "tillsim bench: backend " << backend->name() << " (" << backend->description() << ")\n";
  backend->upload(s);
  backend->advance(opt.warmup);
  // One untimed call of the timed length: CUDA builds the graphs that call replays here.
  backend->advance(opt.steps);
  (void)backend->status();  // waits for the warm-up steps
  // advance() returns after its overflow check, which waits for the device; status() too.
  const auto t0 = std::chrono::steady_clock::now();
  backend->advance(opt.steps);
  const BackendStatus st = backend->status();
  const auto t1 = std::chrono::steady_clock::now();
  const double seconds = std::chrono::duration<double>(t1 - t0).count();
  const double us_per_step = 1e6 * seconds / double(opt.steps);
  const double grain_steps = double(n) * double(opt.steps) / seconds;
  uint64_t bytes = 0;
#if defined(TILLSIM_HAVE_CUDA)
  bytes = cuda_device_bytes(*backend);
#endif
  char line[256];
  out << "  backend       " << backend->name() << "\n";
  out << "  precision     " << (sizeof(Real) == 8 ? "double" : "float") << "\n";
  out << "  grains        " << n << "\n";
  out << "  steps         " << opt.steps << " (after " << opt.warmup << " warm-up)\n";
  EnsembleFigures ens;
  if (opt.copies > 1) {
    State single = s;
    backend->download(single);
    ens = time_copies(opt, s, single);
  }
  std::string gather;
#if defined(TILLSIM_HAVE_CUDA)
  gather = cuda_gather_name(*backend);
  if (!gather.empty()) out << "  gather        " << gather << "\n";
#endif
  const FluidParams& f = s.params.fluid;
  if (f.enabled) {
    std::snprintf(line, sizeof line,
                  "  fluid grid    %d x %d x %d cells, every %d steps, %s; last solve %d sweeps, residual %.3g\n", f.nx,
                  f.ny, f.nz, f.n_dem, opt.fluid_solver.c_str(), st.fluid_iterations, double(st.fluid_residual));
    out << line;
  } else {
    out << "  fluid grid    - (dry)\n";
  }
  out << "  max_contacts  " << opt.max_contacts << " (seen " << st.max_contacts_seen << ")\n";
  std::snprintf(line, sizeof line, "  us/step       %.2f\n", us_per_step);
  out << line;
  std::snprintf(line, sizeof line, "  grain-steps/s %.4g\n", grain_steps);
  out << line;
  if (opt.copies > 1) {
    std::snprintf(line, sizeof line,
                  "  copies        %d, each its own backend, advanced in turn (chunks of up to %lld steps); "
                  "each ends in the single copy's state\n",
                  int(opt.copies), static_cast<long long>(kEnsembleChunk));
    out << line;
    std::snprintf(line, sizeof line,
                  "  us/step       %.2f for every copy to take a step (%d copies), %.2f per copy-step\n",
                  ens.us_per_step, int(opt.copies), ens.us_per_step / opt.copies);
    out << line;
    std::snprintf(line, sizeof line, "  grain-steps/s %.4g aggregate (%.3g x the single copy's)\n",
                  ens.grain_steps_per_s, ens.grain_steps_per_s / grain_steps);
    out << line;
  }
  if (bytes) {
    std::snprintf(line, sizeof line, "  device bytes  %llu (%.0f per grain)\n", (unsigned long long)bytes,
                  double(bytes) / double(n));
    out << line;
  } else {
    out << "  device bytes  - (host backend)\n";
  }
#if defined(TILLSIM_HAVE_CUDA)
  const std::string stages = cuda_profile_steps(*backend, std::min<int64_t>(opt.steps, 50));
  if (!stages.empty()) out << "  per stage (mean of " << std::min<int64_t>(opt.steps, 50) << " steps):\n" << stages;
#endif
  std::snprintf(line, sizeof line,
                "BENCH %s %s grains=%llu steps=%lld us_per_step=%.2f grain_steps_per_s=%.4g "
                "bytes_per_grain=%.0f gather=%s fluid=%s sweeps=%d\n",
                backend->name().c_str(), sizeof(Real) == 8 ? "double" : "float", (unsigned long long)n,
                (long long)opt.steps, us_per_step, grain_steps, bytes ? double(bytes) / double(n) : 0.0,
                gather.empty() ? "-" : gather.substr(0, gather.find(' ')).c_str(), f.enabled ? "yes" : "no",
                f.enabled ? int(st.fluid_iterations) : 0);
  out << line;
  if (opt.copies > 1) {
    std::snprintf(line, sizeof line,
                  "ENSEMBLE %s %s grains=%llu copies=%d steps=%lld us_per_step=%.2f us_per_member_step=%.2f "
                  "grain_steps_per_s=%.4g single_grain_steps_per_s=%.4g\n",
                  backend->name().c_str(), sizeof(Real) == 8 ? "double" : "float", (unsigned long long)n,
                  int(opt.copies), (long long)opt.steps, ens.us_per_step, ens.us_per_step / opt.copies,
                  ens.grain_steps_per_s, grain_steps);
    out << line;
  }
  return 0;
}

}  // namespace tillsim
