// The walk over the cells next to a cell of a uniform cell grid (the cell itself and its up to 26
// neighbours, wrapped on periodic axes), in one fixed order: z outermost, x innermost, offsets
// -1, 0, +1 along each axis. With cells at least one maximum contact distance wide, every
// partner of a grain lies in the cells this walk visits from the grain's own cell.
#pragma once
#include "tillsim/physics/cell_grid.h"

namespace tillsim {

// The distinct cell coordinates next to coordinate i on an axis of n cells, in the order i - 1, i,
// i + 1: wrapped on a periodic axis, left out beyond the ends of a bounded one (an axis of fewer
// than 3 periodic cells gives each cell once). Returns how many were written to out (1 to 3).
TILLSIM_HD inline int32_t neighbour_coords(int32_t i, int32_t n, int32_t periodic, int32_t out[3]) {
  int32_t m = 0;
  for (int32_t d = -1; d <= 1; ++d) {
    int32_t k = i + d;
    if (k < 0 || k >= n) {
      if (!periodic) continue;
      k = (k + n) % n;
    }
    bool seen = false;
    for (int32_t j = 0; j < m; ++j) seen = seen || out[j] == k;
    if (!seen) out[m++] = k;
  }
  return m;
}

// Calls f(ix, iy, iz) for each distinct cell next to cell (cx, cy, cz) of grid, in the order of
// neighbour_cell (z outermost, x innermost). Uses the grid's cell counts and periodic flags only.
template <class F>
TILLSIM_HD inline void for_each_neighbour(const CellGrid& grid, int32_t cx, int32_t cy, int32_t cz, F&& f) {
  int32_t xs[3], ys[3], zs[3];
  const int32_t mx = neighbour_coords(cx, grid.nx, grid.periodic_x, xs);
  const int32_t my = neighbour_coords(cy, grid.ny, grid.periodic_y, ys);
  const int32_t mz = neighbour_coords(cz, grid.nz, 0, zs);
  for (int32_t kz = 0; kz < mz; ++kz)
    for (int32_t ky = 0; ky < my; ++ky)
      for (int32_t kx = 0; kx < mx; ++kx) f(xs[kx], ys[ky], zs[kz]);
}

// Neighbour c (0..26) of cell (cx, cy, cz) in the walk's order, c = 9 (oz + 1) + 3 (oy + 1) +
// (ox + 1), one cell per call: for the gathers that take the cells one at a time (one CUDA lane
// per cell) and whose order fixes the order of each grain's force sum. False when neighbour c lies
// outside a bounded face; else its index in *cell. Needs at least 3 cells on a periodic axis (as
// make_cell_grid ensures), else a cell comes twice.
TILLSIM_HD inline bool neighbour_cell(int32_t c, int32_t cx, int32_t cy, int32_t cz, const CellGrid& grid,
                                      uint32_t* cell) {
  const int32_t iz = cz + c / 9 - 1;
  if (iz < 0 || iz >= grid.nz) return false;
  int32_t iy = cy + (c / 3) % 3 - 1;
  if (iy < 0 || iy >= grid.ny) {
    if (!grid.periodic_y) return false;
    iy = (iy + grid.ny) % grid.ny;
  }
  int32_t ix = cx + c % 3 - 1;
  if (ix < 0 || ix >= grid.nx) {
    if (!grid.periodic_x) return false;
    ix = (ix + grid.nx) % grid.nx;
  }
  *cell = cell_index(ix, iy, iz, grid);
  return true;
}
constexpr int32_t kNeighbourCells = 27;

}  // namespace tillsim
