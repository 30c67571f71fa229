// Uniform cell grid for the contact search and periodic minimum-image geometry.
// Cells are at least one maximum contact distance (2 r_max) wide, so all partners of a grain lie
// in its own or the 26 neighbouring cells.
#pragma once
#include "tillsim/params.h"

namespace tillsim {

struct CellGrid {
  int32_t nx = 1, ny = 1, nz = 1;  // cells per axis
  Vec3 origin{0, 0, 0};            // m
  Vec3 length{1, 1, 1};            // extent covered, m
  Vec3 inv_size{1, 1, 1};          // cells per metre along each axis, 1/m
  int32_t periodic_x = 0, periodic_y = 0;
  TILLSIM_HD uint32_t n_cells() const { return uint32_t(nx) * uint32_t(ny) * uint32_t(nz); }
};

// Cell coordinate along one axis; positions outside the grid are clamped to the edge cells,
// which keeps neighbouring grains in neighbouring (or the same) cells. Clamping happens before
// the conversion to int, so a diverged grain (far away, inf or NaN) still gets a valid cell.
TILLSIM_HD inline int32_t cell_coord(Real p, Real origin, Real inv_size, int32_t n) {
  const Real u = (p - origin) * inv_size;
  if (!(u >= Real(0))) return 0;  // also NaN
  if (u >= Real(n)) return n - 1;
  return int32_t(u);
}

TILLSIM_HD inline uint32_t cell_index(int32_t ix, int32_t iy, int32_t iz, const CellGrid& g) {
  return (uint32_t(iz) * uint32_t(g.ny) + uint32_t(iy)) * uint32_t(g.nx) + uint32_t(ix);
}

TILLSIM_HD inline uint32_t cell_of(Vec3 x, const CellGrid& g) {
  return cell_index(cell_coord(x.x, g.origin.x, g.inv_size.x, g.nx), cell_coord(x.y, g.origin.y, g.inv_size.y, g.ny),
                    cell_coord(x.z, g.origin.z, g.inv_size.z, g.nz), g);
}

// Minimum-image component of a separation of two wrapped positions (|d| < length). Exactly
// antisymmetric (d -> -d gives the negated result), which keeps the two copies of a contact's
// history exact negatives of each other.
TILLSIM_HD inline Real min_image(Real d, Real length, int32_t periodic) {
  if (!periodic) return d;
  const Real half = Real(0.5) * length;
  if (d > half) return d - length;
  if (d < -half) return d + length;
  return d;
}

TILLSIM_HD inline Vec3 min_image(Vec3 d, const CellGrid& g) {
  return {min_image(d.x, g.length.x, g.periodic_x), min_image(d.y, g.length.y, g.periodic_y), d.z};
}

// Wrap a coordinate into [origin, origin + length) on a periodic axis.
TILLSIM_HD inline Real wrap_coord(Real p, Real origin, Real length, int32_t periodic) {
  if (!periodic) return p;
  Real u = p - origin;
  u -= length * floor(u / length);
  if (u >= length) u -= length;  // guards the rounding case u == length
  return origin + u;
}

}  // namespace tillsim
