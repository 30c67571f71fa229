// The fluid side of the VTK output: State -> FluidFrame (the hook of the pore-pressure solver).
//
// With the fluid enabled and its arrays present, the frame holds the grid (origin, cell size), the
// cell fields p (excess pore pressure), phi, k, dphi/dt, the Darcy flux q and the fluid velocity
// relative to the grains q/phi (fluid_derived_fields), and per grain the fluid force, the excess
// pressure of the grain's cell and the eq. 6 stability ratio. write_vtk_frame then writes
// NAME.fluid.NNNNN.vti, its .pvd series and the grains' fluid arrays.
#include <cmath>
#include <limits>

#include "tillsim/fluid.h"
#include "tillsim/physics/fluid.h"
#include "tillsim/vtk_writer.h"

namespace tillsim {

namespace {

std::vector<double> to_double(const std::vector<Real>& v) { return std::vector<double>(v.begin(), v.end()); }

// The eq. 6 ratio of a grain without vertical contact load is infinite (a free grain): NaN in
// the files, since VTK's ASCII reader cannot read an infinity (the file then loads no points) and
// an infinity spoils ParaView's colour ranges, which skip NaN (drawn in the NaN colour).
std::vector<double> finite_or_nan(const std::vector<Real>& v) {
  std::vector<double> o = to_double(v);
  for (double& x : o)
    if (std::isinf(x)) x = std::numeric_limits<double>::quiet_NaN();
  return o;
}

std::vector<double> interleave(const std::vector<Real>& x, const std::vector<Real>& y, const std::vector<Real>& z) {
  std::vector<double> o;
  if (x.size() != y.size() || x.size() != z.size()) return o;
  o.resize(3 * x.size());
  for (size_t i = 0; i < x.size(); ++i)
    o[3 * i] = double(x[i]), o[3 * i + 1] = double(y[i]), o[3 * i + 2] = double(z[i]);
  return o;
}

int32_t cell_of_axis(Real x, Real origin, Real inv_h, int32_t n) {
  const Real u = std::floor((x - origin) * inv_h);
  if (!(u >= 0)) return 0;  // also NaN
  return u >= Real(n) ? n - 1 : int32_t(u);
}

}  // namespace

bool make_fluid_frame(const State& s, FluidFrame& out) {
  const FluidParams& fp = s.params.fluid;
  if (!fp.enabled) return false;
  const FluidGrid g = make_fluid_grid(s.params);
  const size_t nc = g.n_cells();
  if (nc == 0 || s.fluid.p.size() != nc) return false;
  out = FluidFrame{};
  out.nx = g.nx, out.ny = g.ny, out.nz = g.nz;
  out.origin = g.origin;
  out.spacing = g.h;
  out.pressure = to_double(s.fluid.p);
  if (s.fluid.phi.size() == nc) out.porosity = to_double(s.fluid.phi);
  if (s.fluid.k.size() == nc) out.permeability = to_double(s.fluid.k);
  if (s.fluid.dphi_dt.size() == nc) out.dphi_dt = to_double(s.fluid.dphi_dt);
  const FluidDerivedFields d = fluid_derived_fields(s);
  if (d.qx.size() == nc) out.darcy_flux = interleave(d.qx, d.qy, d.qz);
  if (d.ux.size() == nc) out.relative_fluid_velocity = interleave(d.ux, d.uy, d.uz);

  const GrainArrays& gr = s.grains;
  const size_t n = gr.size();
  if (s.fluid.grain_fx.size() == n)
    out.grain_fluid_force = interleave(s.fluid.grain_fx, s.fluid.grain_fy, s.fluid.grain_fz);
  if (d.stability.size() == n) out.grain_stability_ratio = finite_or_nan(d.stability);
  out.grain_pressure.resize(n);
  for (size_t i = 0; i < n; ++i) {
    const int32_t ci = cell_of_axis(gr.x[i], g.origin.x, g.inv_h.x, g.nx);
    const int32_t cj = cell_of_axis(gr.y[i], g.origin.y, g.inv_h.y, g.ny);
    const int32_t ck = cell_of_axis(gr.z[i], g.origin.z, g.inv_h.z, g.nz);
    out.grain_pressure[i] = double(s.fluid.p[fluid_index(ci, cj, ck, g)]);
  }
  return true;
}

}  // namespace tillsim
