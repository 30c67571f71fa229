#include "tillsim/grain_pairs.h"

#include <algorithm>
#include <cmath>

#include "tillsim/physics/contact_gather.h"
#include "tillsim/physics/neighbour_walk.h"

namespace tillsim {

namespace {

// Size classes of a factor 2 in radius below the largest grain; smaller grains share the last.
constexpr int kMaxLevels = 32;

// Cells at least 2 r_max wide (every partner of a grain of radius <= r_max in the 27 cells around
// it) and not many more cells than grains: 8 n + 64 at most, so that a sparse box stays cheap.
CellGrid scan_grid(const State& s, Real r_max, size_t n) {
  const Domain& d = s.params.domain;
  const double L[3] = {double(d.length.x), double(d.length.y), double(d.length.z)};
  const double cap = 8.0 * double(n) + 64.0;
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

// The grains of one size class by cell, on a grid sized by the class's largest radius: a grain
// among far smaller ones costs the cells its reach covers, not a scan of every small grain.
struct Level {
  Real r_max = 0;
  std::vector<uint32_t> members;  // grain ids, ascending
  CellGrid grid;
  std::vector<uint32_t> start, order;  // grains of cell c: order[start[c] .. start[c + 1])
};

int level_of(Real r, Real r_max) {
  int e = 0;
  (void)std::frexp(double(r_max) / double(r), &e);  // r_max / r in [2^(e-1), 2^e)
  return std::min(e - 1, kMaxLevels - 1);
}

void cell_coords(const GrainArrays& g, size_t i, const CellGrid& grid, int32_t c[3]) {
  c[0] = cell_coord(g.x[i], grid.origin.x, grid.inv_size.x, grid.nx);
  c[1] = cell_coord(g.y[i], grid.origin.y, grid.inv_size.y, grid.ny);
  c[2] = cell_coord(g.z[i], grid.origin.z, grid.inv_size.z, grid.nz);
}

std::vector<Level> make_levels(const State& s) {
  const GrainArrays& g = s.grains;
  const Real r_max = *std::max_element(g.radius.begin(), g.radius.end());
  std::vector<Level> levels(kMaxLevels);
  for (size_t i = 0; i < g.size(); ++i) {
    Level& l = levels[size_t(level_of(g.radius[i], r_max))];
    l.members.push_back(uint32_t(i));
    l.r_max = std::max(l.r_max, g.radius[i]);
  }
  levels.erase(std::remove_if(levels.begin(), levels.end(), [](const Level& l) { return l.members.empty(); }),
               levels.end());
  for (Level& l : levels) {  // counting sort by cell, ids ascending within a cell
    l.grid = scan_grid(s, l.r_max, l.members.size());
    const size_t cells = size_t(l.grid.nx) * size_t(l.grid.ny) * size_t(l.grid.nz);
    l.start.assign(cells + 1, 0);
    std::vector<uint32_t> cell(l.members.size());
    for (size_t k = 0; k < l.members.size(); ++k) {
      int32_t c[3];
      cell_coords(g, l.members[k], l.grid, c);
      cell[k] = cell_index(c[0], c[1], c[2], l.grid);
      ++l.start[cell[k] + 1];
    }
    for (size_t c = 0; c < cells; ++c) l.start[c + 1] += l.start[c];
    l.order.resize(l.members.size());
    std::vector<uint32_t> cur(l.start.begin(), l.start.end() - 1);
    for (size_t k = 0; k < l.members.size(); ++k) l.order[cur[cell[k]]++] = l.members[k];
  }
  return levels;
}

// The cell coordinates within k cells of coordinate c on an axis of n cells: wrapped on a
// periodic axis (each cell once), cut at the ends of a bounded one.
std::vector<int32_t> cells_within(int32_t c, int64_t k, int32_t n, int32_t periodic) {
  std::vector<int32_t> out;
  if (periodic && 2 * k + 1 >= n) {
    for (int32_t q = 0; q < n; ++q) out.push_back(q);
    return out;
  }
  const int64_t lo = periodic ? c - k : std::max<int64_t>(0, c - k);
  const int64_t hi = periodic ? c + k : std::min<int64_t>(n - 1, c + k);
  for (int64_t q = lo; q <= hi; ++q) out.push_back(int32_t(((q % n) + n) % n));
  return out;
}

// Calls visit(j) for each grain of level l in the cells that can hold a partner of grain i
// (those within r_i + l.r_max of its cell), until visit returns false.
template <class F>
void walk_level(const GrainArrays& g, size_t i, const Level& l, F&& visit) {
  const CellGrid& grid = l.grid;
  const double reach = double(g.radius[i]) + double(l.r_max);
  // k cells of width 1/inv_size cover the reach: a partner's cell differs from i's by at most k.
  auto cells_for = [reach](double inv_size) { return int64_t(std::ceil(reach * inv_size)); };
  int32_t c[3];
  cell_coords(g, i, grid, c);
  const auto xs = cells_within(c[0], cells_for(double(grid.inv_size.x)), grid.nx, grid.periodic_x);
  const auto ys = cells_within(c[1], cells_for(double(grid.inv_size.y)), grid.ny, grid.periodic_y);
  const auto zs = cells_within(c[2], cells_for(double(grid.inv_size.z)), grid.nz, 0);
  for (int32_t iz : zs)
    for (int32_t iy : ys)
      for (int32_t ix : xs) {
        const uint32_t q = cell_index(ix, iy, iz, grid);
        for (uint32_t t = l.start[q]; t < l.start[q + 1]; ++t)
          if (!visit(size_t(l.order[t]))) return;
      }
}

}  // namespace

OverlapScan scan_overlaps(const State& s, uint32_t cap, double bound) {
  const GrainArrays& g = s.grains;
  const size_t n = g.size();
  OverlapScan out;
  out.partners.assign(n, 0);
  if (n == 0) return out;
  const std::vector<Level> levels = make_levels(s);
  const CellGrid& geometry = levels.front().grid;  // (lengths and periodic flags: the domain's)
  for (size_t i = 0; i < n; ++i) {
    const Vec3 xi{g.x[i], g.y[i], g.z[i]};
    uint32_t& count = out.partners[i];
    auto visit = [&](size_t j) {
      if (j == i) return true;
      Vec3 dv;
      Real d2;
      if (!pair_touching(xi, g.radius[i], Vec3{g.x[j], g.y[j], g.z[j]}, g.radius[j], geometry, &dv, &d2)) return true;
      ++count;
      if (j > i) {  // the pair's overlap once, from its lower id
        const double rs = double(g.radius[i]) + double(g.radius[j]);
        const double ratio = (rs - std::sqrt(double(d2))) / double(std::min(g.radius[i], g.radius[j]));
        if (ratio > bound) ++out.above;
        // Equal overlaps: the lowest pair (i, then j), whatever order the cells are walked in.
        if (ratio > out.worst || (ratio == out.worst && ratio > 0 && j < out.worst_j && i == out.worst_i))
          out.worst = ratio, out.worst_i = i, out.worst_j = j;
      }
      return count <= cap;  // a grain's walk stops at cap + 1 partners: heaped grains cost O(N cap)
    };
    for (const Level& l : levels) {
      if (count > cap) break;
      walk_level(g, i, l, visit);
    }
    if (count > cap && out.first_over_cap == SIZE_MAX) out.first_over_cap = i;
  }
  return out;
}

}  // namespace tillsim
