// Host-side helpers of the pore-pressure stage: setup checks, derived numbers for `tillsim info`,
// derived output fields (Darcy flux, relative fluid velocity, eq. 6 stability ratio), messages.
// The physics itself is in tillsim/physics/fluid.h (host+device).
#pragma once
#include <string>
#include <vector>

#include "tillsim/state.h"

namespace tillsim {

struct FluidGrid;  // tillsim/physics/fluid.h

// One-line InputError for an unusable fluid setup (grid, material, solver settings, arrays),
// naming the file and the section. Called by validate_state when params.fluid.enabled.
void validate_fluid(const State& s, const std::string& where);

// Numbers derived from the settings (mean porosity of the state's field, or of the packing).
struct FluidNumbers {
  Real phi = 0;            // porosity used (mean of the field, else of the packing), -
  Real k = 0;              // Kozeny-Carman permeability at phi, m^2
  Real diffusivity = 0;    // D = k / (beta_f phi eta), m^2/s
  Real dt_fluid = 0;       // n_dem dt, s
  Real h_min = 0;          // smallest cell size, m
  Real explicit_dt = 0;    // h_min^2 / (6 D): stable step of an explicit scheme, s
  Real stiffness = 0;      // D dt_fluid / h_min^2
  Real jacobi_rho = 0;     // spectral radius estimate of the Jacobi iteration of one implicit step
  Real jacobi_sweeps = 0;  // sweeps to reduce an error by `tolerance`: ln(tol)/ln(rho)
  // Chebyshev (fluid/solver = 1): the bound rho_hat of J's spectrum it uses (the row-sum norm, at
  // phi), its per-sweep factor r = rho_hat / (1 + sqrt(1 - rho_hat^2)), and ln(tol)/ln(r).
  Real chebyshev_rho = 0, chebyshev_factor = 0, chebyshev_sweeps = 0;
  // The round-off floor of the Chebyshev residual: near its fixed point every sweep rounds each
  // cell by about an epsilon of Real, and the extrapolation carries that noise on for ~1/(1 - r)
  // sweeps, so max|dp|/max|p| stalls near eps/(1 - r) (Jacobi settles on its fixed point, dp = 0).
  // 4 eps/(1 - r): measured stalls reach 0.9 eps/(1 - r) in single precision.
  Real chebyshev_floor = 0;
  // Jacobi's: one update rounds b + six neighbour terms and its product with the inverse diagonal,
  // eight roundings of at most eps/2 of max|p|, so the rounded iteration may cycle within 4 eps of
  // max|p| instead of settling (measured in single precision: 1.3 to 3.2 eps with p_top from 3e3
  // to 7.7e6 Pa; with p_top = 0 it settled, max|dp| = 0). Not a sure stall, unlike Chebyshev's.
  Real jacobi_floor = 0;
  Real round_off_floor = 0;  // of the chosen solver
  Real sweeps = 0;           // of the chosen solver
  int32_t top_layer = 0;     // first Dirichlet cell layer
};
FluidNumbers fluid_numbers(const State& s);
// Before a run (not when a file is read, which stays readable): a single-precision build refuses
// a Chebyshev fluid/tolerance below chebyshev_floor in one line (InputError naming `where`).
void check_chebyshev_floor(const State& s, const std::string& where);

// The grains and the pore pressure as a coupled pair (docs/physics.md, "Stability of the
// grain-pressure coupling"). A grain moving within its cell changes the cells' porosity; the
// undrained pressure answers like a spring of angular frequency
//   omega_u = sqrt(V / (rho_s V_cell h_min^2 beta_f phi (1 - phi)))   (1/s, V the largest grain),
// and drainage relaxes it at the rate D sum_a h_a^-2 (1/s, D = k(phi) / (beta_f phi eta)). The
// seepage force, the cell-centre gradient interpolated to the grain, is not the exact reaction of
// the porosity gather, so that spring is not conservative: its energy grows (with any time step)
// unless drainage outpaces it. Measured on lattices (tests/test_fluid.cpp): stable while
// number = omega_u / (D sum_a h_a^-2) <= kFluidCouplingLimit, growing from about 1.5 times that.
// Evaluated at the densest porosity a packing reaches (kDensestPorosity, or phi_min when larger):
// number is proportional to eta, so eta_max = eta limit / number.
constexpr Real kFluidCouplingLimit = Real(2) / Real(3);
constexpr Real kDensestPorosity = Real(0.36);  // random close packing of spheres, -
struct FluidCoupling {
  Real phi = 0;       // porosity it is evaluated at, -
  Real omega = 0;     // omega_u, 1/s
  Real drainage = 0;  // D sum_a h_a^-2, 1/s
  Real number = 0;    // omega / drainage, -
  Real eta_max = 0;   // the largest eta with number <= kFluidCouplingLimit, Pa s
};
// Of a state with the fluid enabled and at least one grain, at porosity phi.
FluidCoupling fluid_coupling(const State& s, Real phi);
// The porosity the run's check evaluates it at: kDensestPorosity, or phi_min when larger.
Real fluid_coupling_porosity(const FluidParams& f);
// Before a run (like the time step's bound): InputError naming `where`, fluid/eta and the largest
// stable eta when the coupling number at fluid_coupling_porosity exceeds kFluidCouplingLimit,
// unless `force` or the porosity is held fixed (fluid/fixed_porosity: it does not answer).
void check_fluid_coupling(const State& s, const std::string& where, bool force);

// A warning (one line, no trailing newline) when the settings make the Jacobi solve stiff
// (expected sweeps above max_iter, or D dt_f/h^2 > 1e3); empty when fine.
std::string fluid_stiffness_warning(const State& s);

// RunError text after `count` consecutive unconverged fluid steps. With fluid/tolerance below
// `round_off_floor` (FluidNumbers::round_off_floor; 0: not known) it names fluid/tolerance and the
// floor, which no number of sweeps gets below, instead of fluid/max_iter.
std::string fluid_unconverged_message(int32_t count, int64_t step, Real residual, int32_t iterations,
                                      const FluidParams& f, Real round_off_floor = 0);

// Derived fields of a state with the fluid enabled and its arrays present.
struct FluidDerivedFields {
  std::vector<Real> qx, qy, qz;  // per cell: Darcy flux q = -(k/eta) grad p_total, m/s
  std::vector<Real> ux, uy, uz;  // per cell: fluid velocity relative to the grains q/phi, m/s
  std::vector<Real> gx, gy, gz;  // per cell: grad p_total, Pa/m
  std::vector<Real> stability;   // per grain: eq. 6 ratio |grad_xy p_total| V / (mu |f_z,contact|)
};
FluidDerivedFields fluid_derived_fields(const State& s);

// The cell arrays a backend's fluid stage starts from (grid g of s.params, g.n_cells() each):
// those of the file where present, else p = p_top(t) (Pa), phi = phi_max and 0 for the others;
// with fluid/fixed_porosity (a rigid porous frame) k from phi, and no porosity change or grain
// velocity. Both backends upload exactly these, so they start from the same bits.
struct FluidArrays {
  std::vector<Real> p, phi, dphi_dt, k, vx, vy, vz;
};
FluidArrays stage_fluid_arrays(const State& s, const FluidGrid& g);

}  // namespace tillsim
