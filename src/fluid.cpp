// Host helpers of the pore-pressure stage: setup checks, derived numbers, derived output fields.
#include "tillsim/fluid.h"

#include "tillsim/contact_load.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>
#include <sstream>

#include "tillsim/error.h"
#include "tillsim/fluid_solve_log.h"
#include "tillsim/packing_column.h"
#include "tillsim/physics/fluid.h"
#include "tillsim/timestep.h"

namespace tillsim {

namespace {

std::string num(Real v) {
  char b[64];
  auto r = std::to_chars(b, b + sizeof b, v);
  return std::string(b, r.ptr);
}

[[noreturn]] void fail(const std::string& where, const std::string& section, const std::string& msg) {
  throw InputError(where + ": section '" + section + "': " + msg + "; fix the input");
}

void positive(const std::string& where, const char* sec, Real v, const char* unit) {
  if (!std::isfinite(v) || !(v > 0)) fail(where, sec, "value " + num(v) + " " + unit + " (must be finite and > 0)");
}
void finite(const std::string& where, const char* sec, Real v) {
  if (!std::isfinite(v)) fail(where, sec, "value " + num(v) + " is not finite");
}
void flag01(const std::string& where, const char* sec, int32_t v) {
  if (v != 0 && v != 1) fail(where, sec, "value " + std::to_string(v) + " (must be 0 or 1)");
}
void at_least(const std::string& where, const char* sec, int32_t v, int32_t lo) {
  if (v < lo) fail(where, sec, "value " + std::to_string(v) + " (must be >= " + std::to_string(lo) + ")");
}

// A cell field: absent (empty) or one finite value per cell.
void cell_field(const std::string& where, const char* sec, const std::vector<Real>& a, size_t nc) {
  if (a.empty()) return;
  if (a.size() != nc)
    fail(where, sec, "has " + std::to_string(a.size()) + " cells, but fluid/grid has " + std::to_string(nc));
  for (size_t c = 0; c < a.size(); ++c)
    if (!std::isfinite(a[c]))
      fail(where, sec, "cell " + std::to_string(c) + " has value " + num(a[c]) + " (must be finite)");
}

// Mean porosity to base the derived numbers on: the field when present, else the packing.
Real representative_porosity(const State& s) {
  const FluidParams& f = s.params.fluid;
  double phi = 0;
  if (!s.fluid.phi.empty()) {
    for (Real v : s.fluid.phi) phi += double(v);
    phi /= double(s.fluid.phi.size());
    // Cells above the column sit at phi_max: average the column only when a wall marks it.
  } else {
    const double packing = packing_column(s.grains, s.params.domain, s.params.top).porosity();
    phi = std::isfinite(packing) ? packing : double(f.phi_max);
  }
  return std::clamp(Real(phi), f.phi_min, f.phi_max);
}

// x with 3 significant digits.
std::string three_digits(double x) {
  std::ostringstream m;
  m.precision(3);
  m << x;
  return m.str();
}

// The unit of the third significant digit of v > 0.
double third_digit(Real v) { return std::pow(10.0, std::floor(std::log10(double(v))) - 2); }

// v rounded down to 3 significant digits, for a limit the user may copy into the input.
std::string floor3(Real v) {
  if (!(v > 0) || !std::isfinite(v)) return num(v);
  const double scale = third_digit(v);
  return three_digits(std::floor(double(v) / scale * (1 + 1e-12)) * scale);
}

// v rounded up to 3 significant digits, for a bound the user may copy into the input and meet:
// the text, read back as a Real, is at least v (a digit more where printing rounded it down).
std::string ceil3(Real v) {
  if (!(v > 0) || !std::isfinite(v)) return num(v);
  const double scale = third_digit(v);
  for (double digits = std::ceil(double(v) / scale);; digits += 1) {
    const std::string text = three_digits(digits * scale);
    if (Real(std::stod(text)) >= v) return text;
  }
}

}  // namespace

Real fluid_coupling_porosity(const FluidParams& f) { return std::max(kDensestPorosity, f.phi_min); }

FluidCoupling fluid_coupling(const State& s, Real phi) {
  const FluidParams& f = s.params.fluid;
  const FluidGrid g = make_fluid_grid(s.params);
  FluidCoupling c;
  c.phi = phi;
  const Real r_max = largest_radius(s);
  const Real v = Real(4) / Real(3) * kPi * r_max * r_max * r_max;  // m^3
  const Real v_cell = g.h.x * g.h.y * g.h.z;
  const Real h_min = std::min({g.h.x, g.h.y, g.h.z});
  c.omega = std::sqrt(v / (s.params.material.rho_s * v_cell * h_min * h_min * f.beta_f * c.phi * (1 - c.phi)));
  const Real d = kozeny_carman(c.phi, f.k_c) / (f.beta_f * c.phi * f.eta);  // m^2/s
  c.drainage = d * (g.inv_h.x * g.inv_h.x + g.inv_h.y * g.inv_h.y + g.inv_h.z * g.inv_h.z);
  c.number = c.omega / c.drainage;
  c.eta_max = f.eta * kFluidCouplingLimit / c.number;
  return c;
}

void check_fluid_coupling(const State& s, const std::string& where, bool force) {
  const FluidParams& f = s.params.fluid;
  // (A rigid frame, fixed_porosity: the porosity does not answer the grains.)
  if (!f.enabled || f.fixed_porosity || s.grains.size() == 0 || force) return;
  const FluidCoupling c = fluid_coupling(s, fluid_coupling_porosity(f));
  if (c.number <= kFluidCouplingLimit) return;
  std::ostringstream m;
  m.precision(3);
  m << "value " << f.eta << " Pa s couples the grains and the pore pressure unstably (coupling number " << c.number
    << " > 2/3 at porosity " << c.phi << ": the undrained pressure's spring, " << c.omega << " 1/s, outpaces drainage, "
    << c.drainage << " 1/s; docs/physics.md): the largest stable fluid/eta is " << floor3(c.eta_max)
    << " Pa s (or raise fluid/k_c, lower fluid/beta_f, use coarser cells, or --force)";
  fail(where, "fluid/eta", m.str());
}

// A single-precision Chebyshev solve asked for a residual below its round-off floor
// (FluidNumbers::chebyshev_floor) would sweep to max_iter in every step and stop the run as
// unconverged. Double precision's floor (~1e-14) is left to max_iter, as before.
void check_chebyshev_floor(const State& s, const std::string& where) {
  const FluidParams& f = s.params.fluid;
  if (!f.enabled) return;
  if (std::numeric_limits<Real>::digits >= std::numeric_limits<double>::digits) return;
  if (f.solver != int32_t(FluidSolver::kChebyshev)) return;
  const FluidNumbers n = fluid_numbers(s);
  if (!(f.tolerance < n.chebyshev_floor)) return;
  std::ostringstream m;
  m.precision(3);
  m << "value " << f.tolerance << " is below what Chebyshev sweeps reach in this single-precision build (round-off "
    << "keeps max|dp|/max|p| near eps/(1 - r), r = " << n.chebyshev_factor << " per sweep): use fluid/tolerance >= "
    << ceil3(n.chebyshev_floor) << ", fluid/solver 0 (Jacobi), or a double-precision build";
  fail(where, "fluid/tolerance", m.str());
}

void validate_fluid(const State& s, const std::string& where) {
  const FluidParams& f = s.params.fluid;
  flag01(where, "fluid/enabled", f.enabled);
  if (!f.enabled) return;
  const Domain& d = s.params.domain;
  const int32_t n[3] = {f.nx, f.ny, f.nz};
  const Real L[3] = {d.length.x, d.length.y, d.length.z};
  const Real r_max = largest_radius(s);
  for (int a = 0; a < 3; ++a) {
    const char axis = "xyz"[a];
    if (n[a] < 3)
      fail(where, "fluid/grid",
           std::to_string(n[a]) + " cells along " + axis + " (the fluid grid needs at least 3 cells per axis)");
    const Real h = L[a] / Real(n[a]);
    if (h < Real(2) * r_max)
      fail(where, "fluid/grid",
           std::to_string(n[a]) + " cells along " + axis + " are " + num(h) +
               " m wide, smaller than the largest grain diameter " + num(Real(2) * r_max) + " m (use at most " +
               std::to_string(int64_t(std::floor(L[a] / (2 * r_max)))) + " cells along " + axis + ")");
  }
  if (double(f.nx) * double(f.ny) * double(f.nz) > 2.0e8) fail(where, "fluid/grid", "more than 2e8 cells");
  positive(where, "fluid/eta", f.eta, "Pa s");
  positive(where, "fluid/beta_f", f.beta_f, "1/Pa");
  positive(where, "fluid/k_c", f.k_c, "m^2");
  if (!std::isfinite(f.rho_f) || f.rho_f < 0)
    fail(where, "fluid/rho_f", "value " + num(f.rho_f) + " kg/m^3 (must be finite and >= 0)");
  if (!(f.phi_min > 0) || !(f.phi_max < 1) || !(f.phi_min < f.phi_max))
    fail(where, "fluid/phi_min",
         "porosity clamp [" + num(f.phi_min) + ", " + num(f.phi_max) +
             "] (must satisfy 0 < phi_min < phi_max < 1; see fluid/phi_max)");
  finite(where, "fluid/p_top", f.p_top);
  finite(where, "fluid/p_top_amp", f.p_top_amp);
  finite(where, "fluid/p_top_freq", f.p_top_freq);
  finite(where, "fluid/gradient", f.grad_x);
  finite(where, "fluid/gradient", f.grad_y);
  positive(where, "fluid/tolerance", f.tolerance, "");
  at_least(where, "fluid/max_iter", f.max_iter, 1);
  at_least(where, "fluid/n_dem", f.n_dem, 1);
  at_least(where, "fluid/max_unconverged", f.max_unconverged, 1);
  flag01(where, "fluid/side_bc", f.side_bc_x);
  flag01(where, "fluid/side_bc", f.side_bc_y);
  flag01(where, "fluid/fixed_porosity", f.fixed_porosity);
  if (f.solver != int32_t(FluidSolver::kJacobi) && f.solver != int32_t(FluidSolver::kChebyshev))
    fail(where, "fluid/solver",
         "value " + std::to_string(f.solver) + " (use 0 for Jacobi or 1 for Chebyshev-accelerated Jacobi)");
  if (s.fluid.unconverged < 0)
    fail(where, "fluid/unconverged", "value " + std::to_string(s.fluid.unconverged) + " (must be >= 0)");

  const size_t nc = size_t(f.nx) * size_t(f.ny) * size_t(f.nz);
  const FluidState& fs = s.fluid;
  cell_field(where, "fluid/pressure", fs.p, nc);
  cell_field(where, "fluid/porosity", fs.phi, nc);
  cell_field(where, "fluid/dphi_dt", fs.dphi_dt, nc);
  cell_field(where, "fluid/permeability", fs.k, nc);
  cell_field(where, "fluid/velocity", fs.vx, nc);
  cell_field(where, "fluid/velocity", fs.vy, nc);
  cell_field(where, "fluid/velocity", fs.vz, nc);
  for (size_t c = 0; c < fs.phi.size(); ++c)
    if (!(fs.phi[c] >= f.phi_min && fs.phi[c] <= f.phi_max))
      fail(where, "fluid/porosity",
           "cell " + std::to_string(c) + " has porosity " + num(fs.phi[c]) + " outside [phi_min, phi_max] = [" +
               num(f.phi_min) + ", " + num(f.phi_max) + "]");
  const size_t ng = s.grains.size();
  for (const std::vector<Real>* a : {&fs.grain_fx, &fs.grain_fy, &fs.grain_fz, &fs.grain_load})
    if (!a->empty() && a->size() != ng)
      fail(where, a == &fs.grain_load ? "fluid/grain_load" : "fluid/grain_force",
           "has " + std::to_string(a->size()) + " rows, but there are " + std::to_string(ng) + " grains");
  if (f.fixed_porosity && fs.phi.empty())
    fail(where, "fluid/porosity", "is missing, but fluid/fixed_porosity = 1 holds the porosity as given");
  if (s.time.step > 0 && (fs.p.empty() || fs.phi.empty()))
    fail(where, fs.p.empty() ? "fluid/pressure" : "fluid/porosity",
         "is missing at time/step = " + std::to_string(s.time.step) +
             " > 0 (a continued run needs the fluid state of its snapshot; start from step 0 to begin a fluid run)");
}

FluidNumbers fluid_numbers(const State& s) {
  FluidNumbers n;
  const FluidParams& f = s.params.fluid;
  if (f.nx <= 0 || f.ny <= 0 || f.nz <= 0) return n;
  const FluidGrid g = make_fluid_grid(s.params);
  n.phi = representative_porosity(s);
  n.k = kozeny_carman(n.phi, f.k_c);
  n.diffusivity = n.k / (f.beta_f * n.phi * f.eta);
  const Real dt = s.params.dt > 0 ? s.params.dt : s.time.dt_eps * critical_time_step(s);
  n.dt_fluid = Real(std::max(1, f.n_dem)) * dt;
  n.h_min = std::min({g.h.x, g.h.y, g.h.z});
  n.explicit_dt = n.h_min * n.h_min / (Real(6) * n.diffusivity);
  n.stiffness = n.diffusivity * n.dt_fluid / (n.h_min * n.h_min);
  n.top_layer = fluid_top_layer(g, s.params.top);
  // Jacobi of (1 + 2 sum r_a) p = ... + r_a (neighbours): the slowest mode per axis is constant
  // on periodic / no-flow axes (cos = 1), cos(pi/(n+1)) between fixed-pressure sides, and
  // cos(pi/(2m+1)) on the m unknown layers between the no-flow bottom and the Dirichlet top.
  const Real rx = n.diffusivity * n.dt_fluid * g.inv_h.x * g.inv_h.x;
  const Real ry = n.diffusivity * n.dt_fluid * g.inv_h.y * g.inv_h.y;
  const Real rz = n.diffusivity * n.dt_fluid * g.inv_h.z * g.inv_h.z;
  const Real cx =
      (!g.periodic_x && f.side_bc_x == int32_t(FluidSideBC::kFixedPressure)) ? std::cos(kPi / Real(g.nx + 1)) : 1;
  const Real cy =
      (!g.periodic_y && f.side_bc_y == int32_t(FluidSideBC::kFixedPressure)) ? std::cos(kPi / Real(g.ny + 1)) : 1;
  const Real cz = std::cos(kPi / Real(2 * std::max(1, n.top_layer) + 1));
  n.jacobi_rho = (2 * rx * cx + 2 * ry * cy + 2 * rz * cz) / (1 + 2 * rx + 2 * ry + 2 * rz);
  n.jacobi_sweeps =
      n.jacobi_rho > 0 && n.jacobi_rho < 1 ? Real(std::log(double(f.tolerance)) / std::log(double(n.jacobi_rho))) : 1;
  n.chebyshev_rho = (2 * rx + 2 * ry + 2 * rz) / (1 + 2 * rx + 2 * ry + 2 * rz);
  n.chebyshev_factor = n.chebyshev_rho / (1 + std::sqrt(1 - n.chebyshev_rho * n.chebyshev_rho));
  n.chebyshev_sweeps = n.chebyshev_factor > 0 && n.chebyshev_factor < 1
                           ? Real(std::log(double(f.tolerance)) / std::log(double(n.chebyshev_factor)))
                           : 1;
  n.sweeps = f.solver == int32_t(FluidSolver::kChebyshev) ? n.chebyshev_sweeps : n.jacobi_sweeps;
  n.chebyshev_floor = n.chebyshev_factor < 1 ? Real(4) * std::numeric_limits<Real>::epsilon() / (1 - n.chebyshev_factor)
                                             : Real(1);
  n.jacobi_floor = Real(4) * std::numeric_limits<Real>::epsilon();
  n.round_off_floor = f.solver == int32_t(FluidSolver::kChebyshev) ? n.chebyshev_floor : n.jacobi_floor;
  return n;
}

std::string fluid_stiffness_warning(const State& s) {
  const FluidParams& f = s.params.fluid;
  if (!f.enabled) return "";
  const FluidNumbers n = fluid_numbers(s);
  std::ostringstream m;
  m.precision(3);
  if (n.sweeps > Real(f.max_iter) || n.stiffness > Real(1e3)) {
    m << "warning: the fluid solve is stiff: D dt_f/h^2 = " << n.stiffness << " (D = " << n.diffusivity
      << " m^2/s, dt_f = " << n.dt_fluid << " s, h = " << n.h_min << " m), Jacobi factor " << n.jacobi_rho << ", about "
      << n.sweeps << " sweeps per fluid step (max_iter " << f.max_iter
      << "): reduce n_dem or dt, coarsen the grid, or raise fluid/eta or fluid/beta_f";
  }
  return m.str();
}

std::string fluid_unconverged_message(int32_t count, int64_t step, Real residual, int32_t iterations,
                                      const FluidParams& f, Real round_off_floor) {
  const char* solver = f.solver == int32_t(FluidSolver::kChebyshev) ? "Chebyshev" : "Jacobi";
  std::ostringstream m;
  m << "fluid pressure solve did not converge for " << count
    << " consecutive fluid steps (fluid/max_unconverged = " << f.max_unconverged << "): at step " << step
    << " the scaled residual is " << residual << " after " << iterations << " " << solver << " sweeps (fluid/tolerance "
    << f.tolerance << ", fluid/max_iter " << f.max_iter << "); ";
  if (f.tolerance < round_off_floor) {
    const bool single = std::numeric_limits<Real>::digits < std::numeric_limits<double>::digits;
    m.precision(3);
    m << "fluid/tolerance is below the round-off floor of " << solver << " sweeps in this "
      << (single ? "single" : "double") << "-precision build (rounding alone keeps max|dp|/max|p| near it, "
      << "whatever fluid/max_iter): use fluid/tolerance >= " << ceil3(round_off_floor)
      << (single ? " or a double-precision build" : "");
  } else {
    m << "raise fluid/max_iter, reduce n_dem or dt, or coarsen the fluid grid";
  }
  return m.str();
}

FluidDerivedFields fluid_derived_fields(const State& s) {
  FluidDerivedFields out;
  const FluidParams& fp = s.params.fluid;
  if (!fp.enabled) return out;
  const FluidGrid g = make_fluid_grid(s.params);
  const size_t nc = g.n_cells();
  if (s.fluid.p.size() != nc || s.fluid.k.size() != nc || s.fluid.phi.size() != nc) return out;
  std::vector<Real> p = s.fluid.p, phi = s.fluid.phi, k = s.fluid.k;
  out.gx.assign(nc, 0), out.gy.assign(nc, 0), out.gz.assign(nc, 0);
  FluidView f{};
  f.n_cells = uint32_t(nc);
  f.p = p.data(), f.phi = phi.data(), f.k = k.data();
  f.gx = out.gx.data(), f.gy = out.gy.data(), f.gz = out.gz.data();
  for (uint32_t c = 0; c < nc; ++c) fluid_cell_gradient(c, g, f);
  out.qx.resize(nc), out.qy.resize(nc), out.qz.resize(nc);
  out.ux.resize(nc), out.uy.resize(nc), out.uz.resize(nc);
  for (uint32_t c = 0; c < nc; ++c) {
    const Vec3 q = fluid_darcy_flux(c, fp, f);
    out.qx[c] = q.x, out.qy[c] = q.y, out.qz[c] = q.z;
    out.ux[c] = q.x / phi[c], out.uy[c] = q.y / phi[c], out.uz[c] = q.z / phi[c];
  }
  // Eq. 6 per grain: |grad_xy p_total| V / (mu f_z), f_z the vertical contact load (the vertical
  // compressive force, contact_load.h): mu f_z is the frictional resistance of the contacts.
  const GrainArrays& gr = s.grains;
  const std::vector<Real> load = s.fluid.grain_load.size() == gr.size() ? s.fluid.grain_load : vertical_contact_load(s);
  out.stability.resize(gr.size());
  for (size_t i = 0; i < gr.size(); ++i) {
    const Vec3 grad = fluid_total_gradient_at(Vec3{gr.x[i], gr.y[i], gr.z[i]}, g, fp, f);
    const Real V = Real(4) / Real(3) * kPi * gr.radius[i] * gr.radius[i] * gr.radius[i];
    const Real fz = load[i];
    const Real num_ = std::sqrt(grad.x * grad.x + grad.y * grad.y) * V;
    const Real den = s.params.material.mu * fz;
    out.stability[i] = den > 0 ? num_ / den : (num_ > 0 ? Real(INFINITY) : Real(0));
  }
  // (the column-integrated transmissivity is sum_k q_xy h_z per column: left to the caller)
  for (uint32_t c = 0; c < nc; ++c) out.gx[c] += fp.grad_x, out.gy[c] += fp.grad_y;
  return out;
}

FluidArrays stage_fluid_arrays(const State& s, const FluidGrid& g) {
  const FluidParams& fp = s.params.fluid;
  const size_t nc = g.n_cells();
  auto from = [&](const std::vector<Real>& src, Real def) {
    return src.size() == nc ? src : std::vector<Real>(nc, def);
  };
  FluidArrays a;
  a.p = from(s.fluid.p, fluid_p_top(fp, s.time.t));
  a.phi = from(s.fluid.phi, fp.phi_max);
  a.dphi_dt = from(s.fluid.dphi_dt, 0);
  a.k = from(s.fluid.k, 0);
  a.vx = from(s.fluid.vx, 0);
  a.vy = from(s.fluid.vy, 0);
  a.vz = from(s.fluid.vz, 0);
  if (fp.fixed_porosity) {
    for (size_t c = 0; c < nc; ++c) a.k[c] = kozeny_carman(a.phi[c], fp.k_c);
    std::fill(a.dphi_dt.begin(), a.dphi_dt.end(), Real(0));
    std::fill(a.vx.begin(), a.vx.end(), Real(0));
    std::fill(a.vy.begin(), a.vy.end(), Real(0));
    std::fill(a.vz.begin(), a.vz.end(), Real(0));
  }
  return a;
}

void FluidSolveLog::reset(int32_t unconverged_from_file, Real floor) {
  *this = FluidSolveLog{};
  unconverged_run = unconverged_from_file;
  round_off_floor = floor;
}

void FluidSolveLog::record(bool converged, int32_t sweeps, Real scaled_residual, int64_t step, const FluidParams& fp) {
  ++steps;
  iterations = sweeps;
  residual = scaled_residual;
  if (converged) {
    unconverged_run = 0;
    return;
  }
  ++unconverged_total;
  ++unconverged_run;
  if (unconverged_run >= fp.max_unconverged)
    throw RunError(fluid_unconverged_message(unconverged_run, step, residual, iterations, fp, round_off_floor));
}

void FluidSolveLog::fill(BackendStatus& st) const {
  st.fluid_steps = steps;
  st.fluid_unconverged_total = unconverged_total;
  st.fluid_unconverged_run = unconverged_run;
  st.fluid_iterations = iterations;
  st.fluid_residual = residual;
}

}  // namespace tillsim
