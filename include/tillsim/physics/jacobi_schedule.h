// The schedule of one fluid step's Jacobi solve (seed eq. 5), the same for every solve path: the
// CPU loop, the CUDA sweep/check kernels and the CUDA one-block kernel. It fixes which sweeps
// reduce the residual, when the solve stops, the Chebyshev weights of each sweep and which of
// the two pressure buffers a sweep reads, so that all paths take the same sweeps with the same bits.
#pragma once
#include "tillsim/fluid_params.h"
#include "tillsim/real.h"

namespace tillsim {

// Chebyshev acceleration (Golub & Varga 1961) of the Jacobi iteration p <- J p + b. J = D^-1 N
// is similar to the symmetric D^-1/2 N D^-1/2 (the system is symmetric with a positive diagonal),
// so its eigenvalues are real, in [-rho, rho]. rho is bounded by J's row-sum norm:
// max_c sum_f a_f / (C + sum_f a_f) < 1 (darcy_prepare_cell's result, reduced with max; an overestimate
// only slows the convergence, an underestimate could diverge). Sweep m (from 1) writes
//   p_{m} = omega_m (J p_{m-1} + b - p_{m-2}) + p_{m-2},
// omega_1 = 1 (a plain Jacobi sweep), omega_2 = 1/(1 - rho^2/2), omega_{m+1} = 1/(1 - rho^2 omega_m/4).
// p_{m-2} at cell c is read only by cell c: the sweep overwrites it in place (the Jacobi target).
TILLSIM_HD inline Real chebyshev_update(Real jacobi, Real p_before_last, Real omega, int32_t m) {
  return m <= 1 ? jacobi : omega * (jacobi - p_before_last) + p_before_last;
}
TILLSIM_HD inline Real chebyshev_next_omega(int32_t m, Real rho2, Real omega_m) {
  return m <= 1 ? Real(1) / (Real(1) - Real(0.5) * rho2) : Real(1) / (Real(1) - Real(0.25) * rho2 * omega_m);
}

// The Jacobi residual is reduced (on the device that holds the field) after every
// kJacobiCheckEvery-th sweep and after the last allowed one (JacobiSchedule::is_check).
constexpr int32_t kJacobiCheckEvery = 4;

// Per-sweep residual contribution of one cell (reduced with max over cells): |p_new - p_old|, and
// |p_new| for the scale. Converged when max|dp| <= tolerance * max(max|p|, 1 Pa).
struct JacobiResidual {
  Real max_dp = 0;
  Real max_p = 0;
};
// max that keeps a NaN on either side: a diverged field never looks converged (NaN <= tol is
// false), and a reduction's result does not depend on its order (std::max and a > b ? a : b drop
// or keep a NaN depending on which side it is on).
TILLSIM_HD inline Real max_keep_nan(Real a, Real b) { return (a > b || a != a) ? a : b; }
TILLSIM_HD inline JacobiResidual jacobi_residual_combine(JacobiResidual a, JacobiResidual b) {
  return {max_keep_nan(a.max_dp, b.max_dp), max_keep_nan(a.max_p, b.max_p)};
}
// One cell's term: the sweep moved it from p to p_new (Pa).
TILLSIM_HD inline JacobiResidual jacobi_cell_residual(Real p_new, Real p) {
  return JacobiResidual{Real(fabs(p_new - p)), Real(fabs(p_new))};
}
TILLSIM_HD inline Real jacobi_scaled_residual(JacobiResidual r) {
  const Real scale = r.max_p > Real(1) ? r.max_p : Real(1);
  return r.max_dp / scale;
}

// Sweeps are numbered it = 1 .. max_iter. A solve runs sweep it, and when is_check(it) reduces
// its residual and stops if converged(scaled residual); without convergence it stops after
// max_iter (always a checked sweep). The sweep count of the step is the it it stopped at.
struct JacobiSchedule {
  int32_t max_iter = 1;    // fluid/max_iter
  Real tolerance = 0;      // of the scaled residual, fluid/tolerance
  bool chebyshev = false;  // fluid/solver = Chebyshev: sweeps are extrapolated (chebyshev_update)

  TILLSIM_HD static JacobiSchedule of(const FluidParams& fp) {
    JacobiSchedule s;
    s.max_iter = fp.max_iter;
    s.tolerance = fp.tolerance;
    s.chebyshev = fp.solver == int32_t(FluidSolver::kChebyshev);
    return s;
  }
  TILLSIM_HD bool is_check(int32_t it) const { return it % kJacobiCheckEvery == 0 || it == max_iter; }
  TILLSIM_HD bool converged(Real scaled_residual) const { return scaled_residual <= tolerance; }

  // rho^2 of the Chebyshev bound from the max-reduced Jacobi ratios of the rows (in max_dp).
  TILLSIM_HD static Real chebyshev_rho2(JacobiResidual bound) { return bound.max_dp * bound.max_dp; }
  // omega_1: the weight of sweep 1. After sweep it with weight omega, the next sweep's is
  // next_omega(it, rho2, omega) (unchanged for plain Jacobi, which never reads it).
  TILLSIM_HD static Real first_omega() { return Real(1); }
  TILLSIM_HD Real next_omega(int32_t it, Real rho2, Real omega) const {
    return chebyshev ? chebyshev_next_omega(it, rho2, omega) : omega;
  }
  // Sweep it's new value of a cell from its Jacobi update and the cell's iterate before last (a
  // reference: read only by Chebyshev, as a plain Jacobi sweep never loads it).
  TILLSIM_HD Real update(Real jacobi, const Real& p_before_last, Real omega, int32_t it) const {
    return chebyshev ? chebyshev_update(jacobi, p_before_last, omega, it) : jacobi;
  }

  // The two pressure buffers alternate: buffer 0 holds p at the start of the solve, sweep it reads
  // buffer read_buffer(it) and writes the other; after `sweeps` sweeps p is in result_buffer(sweeps).
  TILLSIM_HD static int32_t read_buffer(int32_t it) { return (it - 1) & 1; }
  TILLSIM_HD static int32_t result_buffer(int32_t sweeps) { return sweeps & 1; }
};

}  // namespace tillsim
