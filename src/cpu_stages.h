// The loops of one CPU step, written once: the CPU backend runs them over every slot, the
// decomposed backend (src/mpi/) over the slots of the grains its rank owns (the others are ghost
// copies of a neighbour's grains, read by the contact search and never integrated).
#pragma once
#include <cstdint>
#include <vector>

#include "grain_storage.h"
#include "tillsim/physics/verlet_pairs.h"
#include "tillsim/physics/walls.h"

namespace tillsim {

// The slots a stage visits: every slot (on == nullptr), or those with on[s] != 0.
struct SlotMask {
  const uint8_t* on = nullptr;
  bool has(uint32_t s) const { return on == nullptr || on[s] != 0; }
};

// Throws RunError when `next` changes what sizes or shapes an uploaded storage (max_contacts, the
// domain, the fluid grid): that needs a new upload.
void check_params_change(const SimParams& now, const SimParams& next);

// First half of velocity Verlet for the grains (kick_drift), the top wall not included.
void kick_drift_grains(const GrainView& v, const SimParams& p, SlotMask m);
// Second half (finish_kick).
void finish_kick_grains(const GrainView& v, const SimParams& p, SlotMask m);

// Scratch of the cell sort, kept between steps.
struct CellSort {
  std::vector<uint32_t> cell_of, order, cursor, by_id;
};
// Counting sort by cell, visiting grains in id order, so that slots are ordered by (cell, id), a
// function of the state alone; cell_start/end of g filled. Ids are 0..n-1 (dense_ids, one
// process holding every grain) or any distinct values (a rank's owned and ghost grains). On
// return sort.order[s] is the slot the grain now in slot s came from (identity when nothing moved).
void sort_and_bin(GrainStorage& g, const CellGrid& grid, bool dense_ids, CellSort& sort);

// The Verlet list (physics/verlet_list.h) in CSR form and the positions at its build.
struct VerletList {
  std::vector<uint32_t> start, partner;
  std::vector<Real> x0, y0, z0;
  VerletListView view() { return {start.data(), partner.data(), x0.data(), y0.data(), z0.data()}; }
};
// Whether a grain of the mask has moved more than half the skin since the build (an OR: exact,
// any order). half_skin in m.
bool verlet_list_too_old(const GrainView& v, VerletList& list, const CellGrid& grid, Real half_skin, SlotMask m);
// The candidates of every slot of the mask after a fresh bin (none for the other slots): count,
// offsets (prefix sum in slot order), fill; the positions of every slot kept. Throws RunError
// past 2^32 candidates.
void build_verlet_list(const GrainView& v, const CellGrid& grid, Real half_skin, VerletList& list, SlotMask m);

// The contact forces of the slots of the mask (gather_contacts, or gather_contacts_listed over
// `list` when it is given); the largest contact count found.
uint32_t gather_grain_contacts(const GrainView& v, VerletList* list, const CellGrid& grid, const SimParams& p,
                               const WallSet& walls, SlotMask m);

// kick_drift_grains and verlet_list_too_old in one loop (one parallel region instead of two; the
// same operations): true when a grain of the mask has moved more than half_skin (m) since the
// build.
bool kick_drift_and_test(const GrainView& v, const SimParams& p, VerletList& list, const CellGrid& grid, Real half_skin,
                         SlotMask m);

// The list's pairs for the two pair passes (physics/verlet_pairs.h, VerletPairsView): each slot's
// owned suffix of its list, each entry's mirror, and the per-entry state that holds the contact
// history between builds (history_in_list: the columns are then stale until
// store_verlet_pair_history).
struct VerletPairs {
  std::vector<uint32_t> own_begin, mirror;
  std::vector<uint8_t> state, wall_state;
  std::vector<Vec3> d, f, tq, wall_d;  // m, N, N m, m
  bool history_in_list = false;
  VerletPairsView view() {
    return {own_begin.data(), mirror.data(), state.data(),      d.data(),
            f.data(),         tq.data(),     wall_state.data(), wall_d.data()};
  }
};
// After a build of `list` over every slot: the owned suffixes and the mirrors, then the entries'
// history rows from the columns (history_in_list set). Throws RunError for a pair listed on one
// side only.
void build_verlet_pairs(const GrainView& v, VerletList& list, VerletPairs& pairs, int32_t max_contacts);
// The history columns from the entries, in HistoryColumn's order (before a sort moves the columns
// and before a download); nothing when the columns already hold it.
void store_verlet_pair_history(const GrainView& v, VerletList& list, VerletPairs& pairs, int32_t max_contacts);
// The contact forces of every slot by the pair passes over `list` (each pair's law once for both
// grains; the bits of gather_grain_contacts over the list), the entries holding the history. With
// kick != nullptr each grain's second half kick (finish_kick with *kick) follows its force sum in
// the same loop. Every slot: a rank's ghosts would make the pairs' ownership subtle, so the
// decomposition runs the per-grain gather with its mask. The largest contact count found.
uint32_t gather_pair_contacts(const GrainView& v, VerletList& list, VerletPairs& pairs, const CellGrid& grid,
                              const SimParams& p, const WallSet& walls, const SimParams* kick);
// The first grain of the mask in slot order whose contacts exceed max_contacts: its id and count;
// false when none does.
bool first_contact_overflow(const GrainView& v, int32_t max_contacts, SlotMask m, uint32_t* id, uint32_t* count);

}  // namespace tillsim
