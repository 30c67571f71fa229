// The cells of the fluid grid that one rank of a decomposed run holds (docs/parallel.md): the
// columns of its brick and a margin of one ghost column along each cut axis, wrapped across a
// periodic boundary and left out beyond a wall, every layer of z. The held cells form a grid of
// their own, indexed (k ny' + j) nx' + i as fluid_index does, so that the functions of
// physics/fluid.h that read neighbours by index (the rows, the sweeps, the gradients) run on it
// unchanged; an uncut axis is held whole, with its periodic wrap. The maps between local and
// global column indices along x and y are written once. No MPI.
#pragma once
#include <cstdint>
#include <vector>

#include "tillsim/physics/fluid.h"

namespace tillsim {

// One axis of a window: which global cells the local ones are.
struct WindowAxis {
  std::vector<int32_t> global;  // local index -> global index
  std::vector<int32_t> local;   // global index -> a local index that holds it, -1 for none
  int32_t first_owned = 0;      // local index of the brick's first cell
  int32_t owned = 0;            // the brick's cells along the axis
  bool periodic = false;        // the local axis wraps: it is the whole periodic axis
};

// The cells [i0, i1) of an axis of n cells cut into `parts` parts, with their margin.
WindowAxis window_axis(int32_t n, bool periodic, int32_t parts, int32_t i0, int32_t i1);

class FluidWindow {
 public:
  FluidWindow() = default;
  // The brick [i0, i1) x [j0, j1) of `whole` cut into px x py parts.
  FluidWindow(const FluidGrid& whole, int32_t px, int32_t py, int32_t i0, int32_t i1, int32_t j0, int32_t j1);

  // The grid of the held cells: the whole grid's cell size and z, nx and ny of the window, periodic
  // only along an uncut periodic axis (its origin and lengths are the whole grid's, and unused by
  // the index-only functions it is meant for).
  const FluidGrid& grid() const { return local_; }
  uint32_t n_cells() const { return local_.n_cells(); }
  const WindowAxis& x() const { return x_; }
  const WindowAxis& y() const { return y_; }
  // The local column (i' + nx' j') of global column (i, j), or -1 when it is not held.
  int64_t column(int32_t i, int32_t j) const;
  // The local cell of global column (i, j) (held) at layer k.
  uint32_t cell(int32_t i, int32_t j, int32_t k) const {
    return fluid_index(x_.local[size_t(i)], y_.local[size_t(j)], k, local_);
  }
  // The global cell of local cell c.
  uint32_t global_cell(uint32_t c, const FluidGrid& whole) const;

 private:
  FluidGrid local_{};
  WindowAxis x_, y_;
};

}  // namespace tillsim
