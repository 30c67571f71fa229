#include "tillsim/contact_load.h"

#include <algorithm>
#include <cmath>

#include "tillsim/backend.h"
#include "tillsim/physics/contact_gather.h"
#include "tillsim/physics/walls.h"

namespace tillsim {

std::vector<Real> vertical_contact_load(const State& s) {
  const GrainArrays& g = s.grains;
  const ContactHistory& h = s.history;
  const size_t n = g.size();
  std::vector<Real> load(n, Real(0));
  if (h.offset.size() != n + 1) return load;
  Real r_max = 0;
  for (Real r : g.radius) r_max = std::max(r_max, r);
  const CellGrid grid = make_cell_grid(s.params, r_max);
  const WallSet walls = make_walls(s.params);
  const Vec3 zero{0, 0, 0};
  for (size_t i = 0; i < n; ++i) {
    const Vec3 xi{g.x[i], g.y[i], g.z[i]}, vi{g.vx[i], g.vy[i], g.vz[i]}, wi{g.wx[i], g.wy[i], g.wz[i]};
    Real sum = 0;
    for (uint64_t e = h.offset[i]; e < h.offset[i + 1] && e < h.partner.size(); ++e) {
      const uint32_t pj = h.partner[e];
      Vec3 normal{0, 0, 0};
      ContactOutcome c{};
      if (is_wall_partner(pj)) {
        const Plane& pl = walls.plane[pj - kWallPartnerBase];
        Real delta = 0;
        if (!wall_touching(pl, xi, g.radius[i], &delta)) continue;
        c = evaluate_wall(pl, delta, g.radius[i], vi, wi, zero, s.params);
        normal = pl.normal;
      } else if (pj < n) {
        const size_t j = pj;
        Vec3 d;
        Real dist2;
        if (!pair_touching(xi, g.radius[i], Vec3{g.x[j], g.y[j], g.z[j]}, g.radius[j], grid, &d, &dist2)) continue;
        if (!(dist2 > 0)) continue;
        c = evaluate_pair(d, dist2, g.radius[i], g.radius[j], vi, wi, Vec3{g.vx[j], g.vy[j], g.vz[j]},
                          Vec3{g.wx[j], g.wy[j], g.wz[j]}, zero, s.params);
        normal = (Real(1) / std::sqrt(dist2)) * d;
      } else {
        continue;
      }
      const Real fn = dot(c.force, normal);  // the tangential part is normal to n
      sum += std::fabs(fn * normal.z);
    }
    load[i] = sum;
  }
  return load;
}

}  // namespace tillsim
