#include "tillsim/grain_sums.h"

#include <algorithm>
#include <cmath>

#include "tillsim/packing_column.h"
#include "tillsim/physics/integrator.h"
#include "tillsim/physics/walls.h"

namespace tillsim {

void GrainSums::add_grain(const GrainMotion& g, Real rho) {
  const double rad = double(g.r);
  const double vol = sphere_volume(rad);
  const double m = double(rho) * vol;
  const double v2 = double(g.vx) * double(g.vx) + double(g.vy) * double(g.vy) + double(g.vz) * double(g.vz);
  const double w2 = double(g.wx) * double(g.wx) + double(g.wy) * double(g.wy) + double(g.wz) * double(g.wz);
  ke_translational.add(0.5 * m * v2);
  ke_rotational.add(0.5 * (0.4 * m * rad * rad) * w2);
  volume.add(vol);
  highest = std::max(highest, double(g.z) + rad);
  if (g.flags == 0) {  // free: the rest test's terms, with the integrator's mass and inertia
    const double mf = double(grain_mass(g.r, rho)), inertia = double(grain_inertia(g.r, rho));
    free_two_e.add(mf * v2 + inertia * w2);
    free_mass.add(mf);
  }
  contacts += g.contacts;
  ++grains;
}

void GrainSums::merge(const GrainSums& o) {
  ke_translational.merge(o.ke_translational);
  ke_rotational.merge(o.ke_rotational);
  volume.merge(o.volume);
  free_two_e.merge(o.free_two_e);
  free_mass.merge(o.free_mass);
  highest = std::max(highest, o.highest);
  contacts += o.contacts;
  grains += o.grains;
}

GrainSums grain_sums(const State& s) {
  const GrainArrays& g = s.grains;
  const auto at = [](const std::vector<Real>& a, size_t i) { return i < a.size() ? a[i] : Real(0); };
  GrainSums sums;
  for (size_t i = 0; i < g.size(); ++i) {
    GrainMotion m;
    m.r = g.radius[i], m.z = at(g.z, i);
    m.vx = at(g.vx, i), m.vy = at(g.vy, i), m.vz = at(g.vz, i);
    m.wx = at(g.wx, i), m.wy = at(g.wy, i), m.wz = at(g.wz, i);
    m.flags = i < g.flags.size() ? g.flags[i] : 0;
    sums.add_grain(m, s.params.material.rho_s);
  }
  for (uint32_t p : s.history.partner)  // (the rows of every grain at once)
    if (!is_wall_partner(p)) ++sums.contacts;
  return sums;
}

}  // namespace tillsim
