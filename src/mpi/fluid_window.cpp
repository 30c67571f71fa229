#include "mpi/fluid_window.h"

namespace tillsim {

WindowAxis window_axis(int32_t n, bool periodic, int32_t parts, int32_t i0, int32_t i1) {
  WindowAxis a;
  a.local.assign(size_t(n), -1);
  if (parts == 1) {  // the whole axis, as one rank holds it
    for (int32_t i = 0; i < n; ++i) a.global.push_back(i), a.local[size_t(i)] = i;
    a.first_owned = 0, a.owned = n, a.periodic = periodic;
    return a;
  }
  // A cut axis: one ghost cell beyond each end of the brick that has a neighbour there (across a
  // periodic boundary too). Its owned cells are never a local end, so no stencil wraps locally.
  const int32_t lo = i0 > 0 || periodic ? 1 : 0;
  const int32_t hi = i1 < n || periodic ? 1 : 0;
  for (int32_t l = 0; l < lo + (i1 - i0) + hi; ++l) {
    const int32_t g = wrap_index(i0 - lo + l, n);
    a.global.push_back(g);
    if (a.local[size_t(g)] < 0) a.local[size_t(g)] = l;
  }
  a.first_owned = lo, a.owned = i1 - i0;
  return a;
}

FluidWindow::FluidWindow(const FluidGrid& whole, int32_t px, int32_t py, int32_t i0, int32_t i1, int32_t j0, int32_t j1)
    : local_(whole),
      x_(window_axis(whole.nx, whole.periodic_x != 0, px, i0, i1)),
      y_(window_axis(whole.ny, whole.periodic_y != 0, py, j0, j1)) {
  local_.nx = int32_t(x_.global.size()), local_.ny = int32_t(y_.global.size());
  local_.periodic_x = x_.periodic ? 1 : 0, local_.periodic_y = y_.periodic ? 1 : 0;
}

int64_t FluidWindow::column(int32_t i, int32_t j) const {
  const int32_t li = x_.local[size_t(i)], lj = y_.local[size_t(j)];
  if (li < 0 || lj < 0) return -1;
  return int64_t(li) + int64_t(local_.nx) * int64_t(lj);
}

uint32_t FluidWindow::global_cell(uint32_t c, const FluidGrid& whole) const {
  int32_t i, j, k;
  fluid_ijk(c, local_, i, j, k);
  return fluid_index(x_.global[size_t(i)], y_.global[size_t(j)], k, whole);
}

}  // namespace tillsim
