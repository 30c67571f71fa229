// Overlapping grain pairs of a state, found on the host with cell grids sized by the grain
// count, not by the domain: work and memory O(N) for any box (a sparse 36 m box of 300 grains
// costs what a dense one does). Grains are split into size classes (a factor 2 in radius each),
// each on its own grid with cells of twice its largest radius, and a grain looks for partners of
// each class in the cells its reach covers there: one huge grain among tiny ones costs O(N), not
// the O(N^2) of a single grid sized by the huge one. Validation (initial overlaps, contact
// overflow) and `tillsim info` (coordination number) use it; no backend is needed.
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

#include "tillsim/state.h"

namespace tillsim {

struct OverlapScan {
  // Per grain: its overlapping grains (the backends' pair_touching), counted up to cap + 1 (the
  // walk of a grain stops there, so grains heaped on one point cost O(N cap), not O(N^2)).
  std::vector<uint32_t> partners;
  double worst = 0;                  // largest overlap / smaller radius over the pairs seen
  size_t worst_i = 0, worst_j = 0;   // its pair, i < j (the lowest pair among equal overlaps)
  size_t above = 0;                  // pairs seen with overlap / smaller radius above `bound`
  size_t first_over_cap = SIZE_MAX;  // first grain with more than cap partners (SIZE_MAX: none)
};

// Needs finite positions inside the domain, radii > 0 and, on a periodic axis, a length of at
// least 3 x 2 r_max (validate_state checks these first).
OverlapScan scan_overlaps(const State& s, uint32_t cap, double bound);

}  // namespace tillsim
