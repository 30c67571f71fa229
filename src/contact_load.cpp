#include "tillsim/contact_load.h"

#include <algorithm>
#include <cmath>
#include <unordered_map>

#include "tillsim/backend.h"
#include "tillsim/physics/contact_gather.h"
#include "tillsim/physics/walls.h"

namespace tillsim {

namespace {

// The load of row i of s (partners looked up by row_of: the row of a grain id, or size_t(-1)).
template <class RowOf>
Real load_of_row(size_t i, const State& s, const CellGrid& grid, const WallSet& walls, RowOf&& row_of) {
  const GrainArrays& g = s.grains;
  const ContactHistory& h = s.history;
  const Vec3 zero{0, 0, 0};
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
    } else {
      const size_t j = row_of(pj);
      if (j >= g.size()) continue;
      Vec3 d;
      Real dist2;
      if (!pair_touching(xi, g.radius[i], Vec3{g.x[j], g.y[j], g.z[j]}, g.radius[j], grid, &d, &dist2)) continue;
      if (!(dist2 > 0)) continue;
      c = evaluate_pair(d, dist2, g.radius[i], g.radius[j], vi, wi, Vec3{g.vx[j], g.vy[j], g.vz[j]},
                        Vec3{g.wx[j], g.wy[j], g.wz[j]}, zero, s.params);
      normal = (Real(1) / std::sqrt(dist2)) * d;
    }
    const Real fn = dot(c.force, normal);  // the tangential part is normal to n
    sum += std::fabs(fn * normal.z);
  }
  return sum;
}

}  // namespace

std::vector<Real> vertical_contact_load(const State& s) {
  const size_t n = s.grains.size();
  std::vector<Real> load(n, Real(0));
  if (s.history.offset.size() != n + 1) return load;
  const Real r_max = largest_radius(s);
  const CellGrid grid = make_cell_grid(s.params, r_max);
  const WallSet walls = make_walls(s.params);
  for (size_t i = 0; i < n; ++i) load[i] = load_of_row(i, s, grid, walls, [](uint32_t id) { return size_t(id); });
  return load;
}

std::vector<Real> vertical_contact_load(const State& s, size_t rows, const std::vector<uint32_t>& ids, Real r_max) {
  const size_t n = s.grains.size();
  std::vector<Real> load(rows, Real(0));
  if (s.history.offset.size() != n + 1 || ids.size() != n) return load;
  std::unordered_map<uint32_t, size_t> row;
  row.reserve(n);
  for (size_t k = 0; k < n; ++k) row.emplace(ids[k], k);
  const CellGrid grid = make_cell_grid(s.params, r_max);
  const WallSet walls = make_walls(s.params);
  auto row_of = [&](uint32_t id) {
    const auto it = row.find(id);
    return it == row.end() ? size_t(-1) : it->second;
  };
  for (size_t i = 0; i < rows && i < n; ++i) load[i] = load_of_row(i, s, grid, walls, row_of);
  return load;
}

}  // namespace tillsim
