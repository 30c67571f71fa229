// The sweeps of one fluid step's pore-pressure solve on the host (seed eq. 5), written once for
// the CPU backend (every cell) and each rank of a decomposed run (the cells it owns, with its
// ghost columns refreshed after each sweep and the residual reduced over the ranks). The
// schedule itself (the checks, the Chebyshev weights, the stop test, the two buffers) is
// JacobiSchedule, which the device solves follow too.
#pragma once
#include <cstdint>

#include "fluid_cells.h"
#include "tillsim/physics/fluid.h"
#include "tillsim/physics/jacobi_schedule.h"

namespace tillsim {

// The residual's max-reduction keeps NaNs (jacobi_residual_combine), as the CUDA one does.
#pragma omp declare reduction(jmax:JacobiResidual                                   \
                              : omp_out = jacobi_residual_combine(omp_out, omp_in)) \
    initializer(omp_priv = JacobiResidual{})

// Fluid loops over few cells are cheaper on one thread than a parallel region (the Jacobi loop
// opens one per sweep).
constexpr uint32_t kFluidParallelCells = 4096;

// The cells a host loop runs over: 0 .. n - 1, or the n listed ones (a rank's own).
struct HostCells {
  uint32_t n = 0;
  const uint32_t* list = nullptr;  // nullptr: every cell

  uint32_t at(int64_t q) const { return list != nullptr ? list[q] : uint32_t(q); }
  // f(c) for each cell.
  template <class F>
  void for_each(F&& f) const {
#pragma omp parallel for schedule(static) if (n >= kFluidParallelCells)
    for (int64_t q = 0; q < int64_t(n); ++q) f(at(q));
  }
  // The max of f(c) over the cells (a JacobiResidual; order-free).
  template <class F>
  JacobiResidual max_over(F&& f) const {
    JacobiResidual r{};
#pragma omp parallel for schedule(static) reduction(jmax : r) if (n >= kFluidParallelCells)
    for (int64_t q = 0; q < int64_t(n); ++q) r = jacobi_residual_combine(r, f(at(q)));
    return r;
  }
};

// How a solve ended: converged or not, after how many sweeps, with what scaled residual.
struct JacobiOutcome {
  bool converged = false;
  int32_t sweeps = 0;
  Real residual = 0;
};

// The sweeps of a solve whose rows are ready (darcy_prepare_cell; rho2 their Chebyshev bound) on
// the grid g of `arrays` (n_cells of them), over `cells`. over_ranks(res) combines a checked
// sweep's residual with the other ranks' (the identity on one process); after_swap() runs once p
// holds the new iterate (a rank refreshes its ghost columns there).
template <class OverRanks, class AfterSwap>
JacobiOutcome host_jacobi_sweeps(const JacobiSchedule& sched, Real rho2, const FluidGrid& g, int32_t k_top, Real p_top,
                                 const HostCells& cells, FluidCells& arrays, uint32_t n_cells, OverRanks&& over_ranks,
                                 AfterSwap&& after_swap) {
  JacobiOutcome out;
  Real omega = JacobiSchedule::first_omega();
  while (out.sweeps < sched.max_iter) {
    const int32_t it = ++out.sweeps;
    const bool check = sched.is_check(it);
    const FluidView f = arrays.view(n_cells);
    // p_next holds the iterate before last (Chebyshev reads it at its own cell only).
    auto update = [&](uint32_t c) {
      return sched.update(darcy_jacobi_update(c, g, f, k_top, p_top), f.p_next[c], omega, it);
    };
    JacobiResidual res{};
    if (check)
      res = over_ranks(cells.max_over([&](uint32_t c) {
        const Real pn = update(c);
        f.p_next[c] = pn;
        return jacobi_cell_residual(pn, f.p[c]);
      }));
    else
      cells.for_each([&](uint32_t c) { f.p_next[c] = update(c); });
    omega = sched.next_omega(it, rho2, omega);
    arrays.p.swap(arrays.p_next);  // (the buffers alternate as JacobiSchedule::read_buffer)
    after_swap();
    if (check) {
      out.residual = jacobi_scaled_residual(res);
      if (sched.converged(out.residual)) {
        out.converged = true;
        break;
      }
    }
  }
  return out;
}

}  // namespace tillsim
