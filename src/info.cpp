#include "tillsim/info.h"

#include <algorithm>
#include <cmath>
#include <iomanip>

#include "tillsim/fluid.h"
#include "tillsim/grain_pairs.h"
#include "tillsim/packing_column.h"
#include "tillsim/physics/walls.h"
#include "tillsim/timestep.h"
#include "tillsim/validate.h"

namespace tillsim {

DerivedNumbers derive_numbers(const State& s) {
  DerivedNumbers d;
  d.critical_dt = critical_time_step(s);
  d.auto_dt = s.time.dt_eps * d.critical_dt;
  const GrainArrays& g = s.grains;
  const size_t n = g.size();
  if (n == 0) return d;
  // Contacts now, from the geometry (no backend: its contact grid is sized by the domain, this
  // scan by the grains).
  const OverlapScan scan = scan_overlaps(s, uint32_t(kMaxMaxContacts), double(kMaxInitialOverlap));
  uint64_t grain_contacts = 0;
  for (uint32_t k : scan.partners) grain_contacts += k;
  d.mean_coordination = Real(double(grain_contacts) / double(n));
  const PackingColumn col = packing_column(g, s.params.domain, s.params.top);
  d.packing_height = Real(col.height);
  d.porosity = Real(col.porosity());
  const Real dt = s.params.dt > 0 ? s.params.dt : d.auto_dt;
  d.steps_to_end = int64_t(std::ceil(double((s.time.t_end - s.time.t) / dt)));
  return d;
}

void print_info(const State& s, const std::string& path, std::ostream& out) {
  const GrainArrays& g = s.grains;
  const SimParams& p = s.params;
  const DerivedNumbers d = derive_numbers(s);
  out << std::setprecision(6);  // %g style (6 significant digits) for every number
  out << "file           " << path << "\n";
  out << "name           " << s.name << "   seed " << s.seed << "\n";
  size_t n_fixed = 0, n_driven = 0;
  for (uint32_t f : g.flags) {
    n_fixed += (f & kFlagFixed) ? 1 : 0;
    n_driven += (f & kFlagDriven) ? 1 : 0;
  }
  out << "grains         " << g.size() << " (" << n_fixed << " fixed, " << n_driven << " driven)\n";
  if (g.size()) {
    const auto [rmin, rmax] = std::minmax_element(g.radius.begin(), g.radius.end());
    out << "radius         " << *rmin << " .. " << *rmax << " m\n";
  }
  const Domain& dm = p.domain;
  out << "domain         origin (" << dm.origin.x << ", " << dm.origin.y << ", " << dm.origin.z << ") m, size ("
      << dm.length.x << ", " << dm.length.y << ", " << dm.length.z << ") m, periodic x "
      << (dm.periodic_x ? "yes" : "no") << ", y " << (dm.periodic_y ? "yes" : "no") << "\n";
  static const char* modes[] = {"none", "fixed", "stress", "velocity"};
  out << "bottom wall    ";
  if (p.bottom_wall)
    out << "plane at z = " << dm.origin.z << " m\n";
  else
    out << "none\n";
  out << "top wall       " << modes[std::clamp(p.top.mode, 0, 3)] << ", z = " << p.top.z << " m, vz = " << p.top.vz
      << " m/s";
  if (p.top.mode == int32_t(TopWallMode::kStress))
    out << ", sigma0 = " << p.top.sigma0 << " Pa, A = " << p.top.sigma_amp << " Pa, f = " << p.top.sigma_freq
        << " Hz, mass = " << p.top.mass << " kg";
  if (p.top.mode == int32_t(TopWallMode::kVelocity)) out << ", velocity = " << p.top.velocity << " m/s";
  if (p.top.mode != int32_t(TopWallMode::kNone)) {
    out << ", friction mu = " << make_walls(p).plane[kWallTop].mu;
    if (!p.top.own_mu) out << " (the grains')";
    if (p.top.own_mu && p.top.mu == 0) out << " (frictionless)";
  }
  out << "\n";
  if (p.profile.n > 0) {
    out << "shear profile  " << p.profile.n << " points, v_x from " << p.profile.vx[0] << " to "
        << p.profile.vx[p.profile.n - 1] << " m/s\n";
  }
  out << "material       E = " << p.material.E << " Pa, mu = " << p.material.mu << ", rho_s = " << p.material.rho_s
      << " kg/m^3, gamma_n = " << p.material.gamma_n << " N s/m\n";
  out << "gravity        (" << p.gravity.x << ", " << p.gravity.y << ", " << p.gravity.z << ") m/s^2\n";
  out << "time           t = " << s.time.t << " s, t_end = " << s.time.t_end << " s, file_dt = " << s.time.file_dt
      << " s, step " << s.time.step << ", next file " << s.time.file_index << "\n";
  out << "time step      dt = ";
  if (p.dt > 0)
    out << p.dt << " s";
  else
    out << "automatic";
  out << ", critical sqrt(m_min/k_max) = " << d.critical_dt << " s, automatic " << d.auto_dt << " s (eps "
      << s.time.dt_eps << ")\n";
  out << "steps to end   " << d.steps_to_end << "\n";
  if (s.stop.enabled)
    out << "stop           mean |volumetric strain rate| over the last " << s.stop.hold_time << " s < " << s.stop.rate
        << " 1/s, and at rest: the wall's |v_z|/h and the free grains' rms speed / h below " << s.stop.rate
        << " 1/s times tillsim run's --stop-wall-factor and --stop-grain-factor (default 1)\n";
  out << "contacts       max " << p.max_contacts << " per grain, mean coordination number " << d.mean_coordination
      << "\n";
  out << "porosity       " << d.porosity << " (packing height " << d.packing_height << " m)\n";
  const FluidParams& f = p.fluid;
  if (!f.enabled) {
    out << "fluid          off\n";
    return;
  }
  const FluidNumbers fn = fluid_numbers(s);
  static const char* bc[] = {"no-flow", "fixed pressure"};
  auto side = [&](int32_t periodic, int32_t b) { return periodic ? "periodic" : bc[std::clamp(b, 0, 1)]; };
  out << "fluid grid     " << f.nx << " x " << f.ny << " x " << f.nz << " cells of (" << dm.length.x / f.nx << ", "
      << dm.length.y / f.ny << ", " << dm.length.z / f.nz << ") m; x " << side(dm.periodic_x, f.side_bc_x) << ", y "
      << side(dm.periodic_y, f.side_bc_y) << ", bottom no-flow, top p_top from layer " << fn.top_layer << "\n";
  out << "fluid          eta = " << f.eta << " Pa s, beta_f = " << f.beta_f << " 1/Pa, k_c = " << f.k_c
      << " m^2, rho_f = " << f.rho_f << " kg/m^3, phi in [" << f.phi_min << ", " << f.phi_max << "]"
      << (f.fixed_porosity ? ", porosity fixed (rigid frame)" : "") << "\n";
  out << "fluid bounds   p_top = " << f.p_top << " + " << f.p_top_amp << " sin(2 pi " << f.p_top_freq
      << " t) Pa, imposed gradient (" << f.grad_x << ", " << f.grad_y << ") Pa/m\n";
  const bool cheb = f.solver == int32_t(FluidSolver::kChebyshev);
  out << "fluid solver   " << (cheb ? "Chebyshev-accelerated Jacobi" : "Jacobi") << " every " << f.n_dem
      << " steps (dt_f = " << fn.dt_fluid << " s), tolerance " << f.tolerance << ", max_iter " << f.max_iter
      << ", stop after " << f.max_unconverged << " unconverged steps in a row\n";
  out << "fluid derived  phi ~ " << fn.phi << ", k = " << fn.k
      << " m^2, hydraulic diffusivity D = k/(beta_f phi eta) = " << fn.diffusivity
      << " m^2/s, explicit stable step h^2/(6D) = " << fn.explicit_dt << " s, D dt_f/h^2 = " << fn.stiffness
      << ", Jacobi convergence factor ~ " << fn.jacobi_rho << " (~" << std::llround(double(fn.jacobi_sweeps))
      << " sweeps per step), Chebyshev factor ~ " << fn.chebyshev_factor << " (~"
      << std::llround(double(fn.chebyshev_sweeps)) << " sweeps)\n";
  if (!f.fixed_porosity && s.grains.size() > 0) {
    const FluidCoupling c = fluid_coupling(s, fluid_coupling_porosity(f));
    out << "fluid coupling number " << c.number << " at porosity " << c.phi << " (stable up to 2/3; tillsim run "
        << "refuses more), largest stable eta " << c.eta_max << " Pa s (docs/physics.md)\n";
  }
  const std::string warn = fluid_stiffness_warning(s);
  if (!warn.empty()) out << "fluid warning  " << warn << "\n";
}

}  // namespace tillsim
