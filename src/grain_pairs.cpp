#include "tillsim/grain_pairs.h"

#include <algorithm>
#include <cmath>

#include "tillsim/physics/contact_gather.h"
#include "tillsim/physics/neighbour_walk.h"

namespace tillsim {

namespace {

// Cells at least 2 r_max wide (every partner of a grain in the 27 cells around it) and not many
// more cells than grains: 8 N + 64 at most, so that a sparse box stays cheap.
CellGrid scan_grid(const State& s, Real r_max) {
  const Domain& d = s.params.domain;
  const double L[3] = {double(d.length.x), double(d.length.y), double(d.length.z)};
  const double cap = 8.0 * double(s.grains.size()) + 64.0;
  double width = 2.0 * double(r_max);
  int32_t nc[3] = {1, 1, 1};
  for (int it = 0; it < 64; ++it) {
    double total = 1;
    for (int a = 0; a < 3; ++a) {
      nc[a] = int32_t(std::max(1.0, std::min(std::floor(L[a] / width), 1e6)));
      total *= double(nc[a]);
    }
    if (total <= cap) break;
    width *= std::cbrt(total / cap) * 1.01;
  }
  CellGrid g;
  g.nx = nc[0], g.ny = nc[1], g.nz = nc[2];
  g.origin = d.origin;
  g.length = d.length;
  g.inv_size = {Real(nc[0]) / d.length.x, Real(nc[1]) / d.length.y, Real(nc[2]) / d.length.z};
  g.periodic_x = d.periodic_x, g.periodic_y = d.periodic_y;
  return g;
}

}  // namespace

OverlapScan scan_overlaps(const State& s, uint32_t cap, double bound) {
  const GrainArrays& g = s.grains;
  const size_t n = g.size();
  OverlapScan out;
  out.partners.assign(n, 0);
  if (n == 0) return out;
  const Real r_max = *std::max_element(g.radius.begin(), g.radius.end());
  const CellGrid grid = scan_grid(s, r_max);
  auto cell_of = [&](size_t i, int32_t c[3]) {
    c[0] = cell_coord(g.x[i], grid.origin.x, grid.inv_size.x, grid.nx);
    c[1] = cell_coord(g.y[i], grid.origin.y, grid.inv_size.y, grid.ny);
    c[2] = cell_coord(g.z[i], grid.origin.z, grid.inv_size.z, grid.nz);
  };
  // Grains by cell (counting sort): start[c] .. start[c + 1] in `order`.
  const size_t cells = size_t(grid.nx) * size_t(grid.ny) * size_t(grid.nz);
  std::vector<uint32_t> start(cells + 1, 0), cell(n), order(n);
  for (size_t i = 0; i < n; ++i) {
    int32_t c[3];
    cell_of(i, c);
    cell[i] = cell_index(c[0], c[1], c[2], grid);
    ++start[cell[i] + 1];
  }
  for (size_t k = 0; k < cells; ++k) start[k + 1] += start[k];
  {
    std::vector<uint32_t> cur(start.begin(), start.end() - 1);
    for (size_t i = 0; i < n; ++i) order[cur[cell[i]]++] = uint32_t(i);
  }
  for (size_t i = 0; i < n; ++i) {
    int32_t c[3];
    cell_of(i, c);
    const Vec3 xi{g.x[i], g.y[i], g.z[i]};
    uint32_t& count = out.partners[i];
    for_each_neighbour(grid, c[0], c[1], c[2], [&](int32_t ix, int32_t iy, int32_t iz) {
      const uint32_t q = cell_index(ix, iy, iz, grid);
      for (uint32_t t = start[q]; t < start[q + 1] && count <= cap; ++t) {
        const size_t j = order[t];
        if (j == i) continue;
        Vec3 dv;
        Real d2;
        if (!pair_touching(xi, g.radius[i], Vec3{g.x[j], g.y[j], g.z[j]}, g.radius[j], grid, &dv, &d2)) continue;
        ++count;
        if (j < i) continue;  // the pair's overlap once, from its lower id
        const double rs = double(g.radius[i]) + double(g.radius[j]);
        const double ratio = (rs - std::sqrt(double(d2))) / double(std::min(g.radius[i], g.radius[j]));
        if (ratio > bound) ++out.above;
        if (ratio > out.worst) out.worst = ratio, out.worst_i = i, out.worst_j = j;
      }
    });
    if (count > cap && out.first_over_cap == SIZE_MAX) out.first_over_cap = i;
  }
  return out;
}

}  // namespace tillsim
