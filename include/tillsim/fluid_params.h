// Parameters of the Darcy pore-pressure grid (seed eq. 5): a plain struct, part of SimParams by
// value (no globals), read by host and device code alike. All quantities are SI.
#pragma once
#include "tillsim/real.h"

namespace tillsim {

// Boundary condition of the fluid on a non-periodic side (x or y).
enum class FluidSideBC : int32_t { kNoFlow = 0, kFixedPressure = 1 };

// Iteration for the implicit pressure step: plain Jacobi (the reference), or Jacobi with Chebyshev
// semi-iterative acceleration (the same sweep, extrapolated with the Golub-Varga weights; about
// the square root of Jacobi's sweep count on a stiff grid).
enum class FluidSolver : int32_t { kJacobi = 0, kChebyshev = 1 };
// "jacobi" / "chebyshev" (the names of the Python builder and `tillsim bench --fluid-solver`).
inline const char* fluid_solver_name(FluidSolver s) { return s == FluidSolver::kChebyshev ? "chebyshev" : "jacobi"; }

struct FluidParams {
  int32_t enabled = 0;             // 1: the fluid stage runs (every n_dem grain steps)
  int32_t nx = 0, ny = 0, nz = 0;  // cells per axis; the grid covers the domain box
  Real eta = Real(1e-3);           // dynamic viscosity eta_f, Pa s
  Real beta_f = Real(4.5e-10);     // adiabatic fluid compressibility, 1/Pa
  Real k_c = Real(1e-12);          // Kozeny-Carman prefactor, m^2: k = k_c phi^3/(1-phi)^2
  Real rho_f = Real(1000);         // fluid density (buoyancy), kg/m^3
  Real phi_min = Real(0.1);        // porosity clamp
  Real phi_max = Real(0.9);
  Real p_top = 0;               // top Dirichlet excess pressure p_0 of p_0 + A sin(2 pi f t), Pa
  Real p_top_amp = 0;           // A, Pa
  Real p_top_freq = 0;          // f, Hz
  Real grad_x = 0, grad_y = 0;  // imposed background gradient G of p_total = p + G.(x - origin), Pa/m
  Real tolerance = Real(1e-8);  // Jacobi: max|dp| / max(max|p|, 1 Pa) per sweep
  int32_t max_iter = 10000;     // Jacobi sweeps per fluid step
  int32_t n_dem = 1;            // fluid step every n_dem grain steps (fluid dt = n_dem dt)
  int32_t side_bc_x = int32_t(FluidSideBC::kNoFlow);  // used only where x is not periodic
  int32_t side_bc_y = int32_t(FluidSideBC::kNoFlow);
  int32_t max_unconverged = 10;                    // consecutive unconverged fluid steps before the run stops
  int32_t fixed_porosity = 0;                      // 1: porosity/permeability held as given (a rigid porous frame)
  int32_t solver = int32_t(FluidSolver::kJacobi);  // FluidSolver; files without fluid/solver: Jacobi
};

}  // namespace tillsim
