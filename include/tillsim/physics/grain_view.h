// Raw pointers to the grain arrays of a backend, in the backend's (cell-sorted) order.
// The same struct is filled with host pointers by the CPU backend and device pointers by CUDA.
#pragma once
#include "tillsim/grain_fields.h"
#include "tillsim/physics/cell_grid.h"

namespace tillsim {

struct GrainView {
  uint32_t n = 0;  // grains
  // One pointer per field of the table (grain_fields.h gives units and meaning), e.g. x, r
  // (radius), fx, flags, n_contacts (may exceed max_contacts), id (original id of the grain in
  // this slot), wall_fz (z-force this grain exerts on the top wall, N), h_col (see below).
#define TILLSIM_GRAIN_VIEW_MEMBER(m, v, T, ...) T* v;
  TILLSIM_GRAIN_FIELDS(TILLSIM_GRAIN_VIEW_MEMBER)
#undef TILLSIM_GRAIN_VIEW_MEMBER
  // Contact history, one table of max_contacts rows of n entries: the grain in slot s owns
  // column h_col[s], its entry k at k * n + h_col[s] (HistoryColumn). The column moves with the
  // grain at a re-sort through h_col (no copy); compact_history puts column s at slot s again
  // now and then, for locality. Entries after the last contact hold kNoPartner.
  uint32_t* h_partner;
  Real *h_dx, *h_dy, *h_dz;
  // Cell list: grains of cell c occupy slots [cell_start[c], cell_end[c]).
  const uint32_t* cell_start;
  const uint32_t* cell_end;
};

// Steps between two compactions of the history table (columns back in slot order). The layout
// never changes results (HistoryColumn); it only keeps a warp's history entries close together
// after grains have changed cells. (An H100 compaction of 1e6 grains moves ~1.8 kB per grain.)
constexpr int64_t kHistoryCompactSteps = 1024;

}  // namespace tillsim
