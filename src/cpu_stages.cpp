#include "cpu_stages.h"

#include <algorithm>
#include <string>

#include "cpu_pair_batch.h"
#include "tillsim/backend.h"
#include "tillsim/error.h"
#include "tillsim/physics/integrator.h"

namespace tillsim {

void check_params_change(const SimParams& now, const SimParams& next) {
  const Domain& a = now.domain;
  const Domain& b = next.domain;
  const bool same_domain = a.origin.x == b.origin.x && a.origin.y == b.origin.y && a.origin.z == b.origin.z &&
                           a.length.x == b.length.x && a.length.y == b.length.y && a.length.z == b.length.z &&
                           a.periodic_x == b.periodic_x && a.periodic_y == b.periodic_y;
  const FluidParams& fa = now.fluid;
  const FluidParams& fb = next.fluid;
  const bool same_fluid_grid = fa.enabled == fb.enabled && fa.nx == fb.nx && fa.ny == fb.ny && fa.nz == fb.nz;
  if (next.max_contacts != now.max_contacts || !same_domain || !same_fluid_grid)
    throw RunError(
        "set_params cannot change max_contacts, the domain or the fluid grid of an uploaded state: upload "
        "the state again");
}

void kick_drift_grains(const GrainView& v, const SimParams& p, SlotMask m) {
#pragma omp parallel for schedule(static)
  for (int64_t s = 0; s < int64_t(v.n); ++s)
    if (m.has(uint32_t(s))) kick_drift(uint32_t(s), v, p);
}

void finish_kick_grains(const GrainView& v, const SimParams& p, SlotMask m) {
#pragma omp parallel for schedule(static)
  for (int64_t s = 0; s < int64_t(v.n); ++s)
    if (m.has(uint32_t(s))) finish_kick(uint32_t(s), v, p);
}

void sort_and_bin(GrainStorage& g, const CellGrid& grid, bool dense_ids, CellSort& sort) {
  const uint32_t n = g.size();
  const uint32_t nc = grid.n_cells();
  GrainView v = g.view();
  sort.cell_of.resize(n);
  sort.by_id.resize(n);  // slots in ascending id
  for (uint32_t s = 0; s < n; ++s) sort.cell_of[s] = cell_of(Vec3{v.x[s], v.y[s], v.z[s]}, grid);
  if (dense_ids) {
    for (uint32_t s = 0; s < n; ++s) sort.by_id[v.id[s]] = s;
  } else {
    for (uint32_t s = 0; s < n; ++s) sort.by_id[s] = s;
    std::sort(sort.by_id.begin(), sort.by_id.end(), [&](uint32_t a, uint32_t b) { return v.id[a] < v.id[b]; });
  }
  sort.cursor.assign(nc + 1, 0);
  for (uint32_t s = 0; s < n; ++s) ++sort.cursor[sort.cell_of[s] + 1];
  for (uint32_t c = 0; c < nc; ++c) sort.cursor[c + 1] += sort.cursor[c];
  for (uint32_t c = 0; c < nc; ++c) {
    g.cell_start[c] = sort.cursor[c];
    g.cell_end[c] = sort.cursor[c + 1];
  }
  sort.order.resize(n);
  for (uint32_t i = 0; i < n; ++i) {
    const uint32_t s = sort.by_id[i];
    sort.order[sort.cursor[sort.cell_of[s]]++] = s;
  }
  // Grains rarely change cell between steps: skip the gather when the order is unchanged.
  bool identity = true;
  for (uint32_t k = 0; k < n && identity; ++k) identity = sort.order[k] == k;
  if (!identity) g.reorder(sort.order);
}

bool verlet_list_too_old(const GrainView& v, VerletList& list, const CellGrid& grid, Real half_skin, SlotMask m) {
  const VerletListView l = list.view();
  const Real h2 = half_skin * half_skin;
  int too_far = 0;
#pragma omp parallel for schedule(static) reduction(|| : too_far)
  for (int64_t s = 0; s < int64_t(v.n); ++s)
    too_far = too_far || (m.has(uint32_t(s)) && verlet_moved_too_far(uint32_t(s), v, l, grid, h2));
  return too_far != 0;
}

void build_verlet_list(const GrainView& v, const CellGrid& grid, Real half_skin, VerletList& list, SlotMask m) {
  const uint32_t n = v.n;
  list.start.assign(size_t(n) + 1, 0);
  uint32_t* start = list.start.data();
#pragma omp parallel for schedule(static)
  for (int64_t s = 0; s < int64_t(n); ++s)
    start[s + 1] = m.has(uint32_t(s)) ? verlet_count_candidates(uint32_t(s), v, grid, half_skin) : 0;
  uint64_t total = 0;
  for (uint32_t s = 0; s < n; ++s) {
    total += start[s + 1];
    if (total > UINT32_MAX)
      throw RunError("the Verlet list has more than 2^32 candidates: use a smaller --skin or --neighbour-list cells");
    start[s + 1] = uint32_t(total);
  }
  list.partner.resize(total);
  uint32_t* partner = list.partner.data();
#pragma omp parallel for schedule(static)
  for (int64_t s = 0; s < int64_t(n); ++s)
    if (m.has(uint32_t(s))) verlet_fill_candidates(uint32_t(s), v, grid, half_skin, partner + start[s]);
  list.x0.assign(v.x, v.x + n);
  list.y0.assign(v.y, v.y + n);
  list.z0.assign(v.z, v.z + n);
}

uint32_t gather_grain_contacts(const GrainView& v, VerletList* list, const CellGrid& grid, const SimParams& p,
                               const WallSet& walls, SlotMask m) {
  uint32_t max_seen = 0;
  if (list != nullptr) {
    const VerletListView l = list->view();
#pragma omp parallel for schedule(static) reduction(max : max_seen)
    for (int64_t s = 0; s < int64_t(v.n); ++s) {
      if (!m.has(uint32_t(s))) continue;
      gather_contacts_listed(uint32_t(s), v, l, grid, p, walls);
      max_seen = std::max(max_seen, v.n_contacts[s]);
    }
  } else {
#pragma omp parallel for schedule(static) reduction(max : max_seen)
    for (int64_t s = 0; s < int64_t(v.n); ++s) {
      if (!m.has(uint32_t(s))) continue;
      gather_contacts(uint32_t(s), v, grid, p, walls);
      max_seen = std::max(max_seen, v.n_contacts[s]);
    }
  }
  return max_seen;
}

bool kick_drift_and_test(const GrainView& v, const SimParams& p, VerletList& list, const CellGrid& grid, Real half_skin,
                         SlotMask m) {
  const VerletListView l = list.view();
  const Real h2 = half_skin * half_skin;
  int too_far = 0;
#pragma omp parallel for schedule(static) reduction(|| : too_far)
  for (int64_t s = 0; s < int64_t(v.n); ++s) {
    if (!m.has(uint32_t(s))) continue;
    kick_drift(uint32_t(s), v, p);
    too_far = too_far || verlet_moved_too_far(uint32_t(s), v, l, grid, h2);
  }
  return too_far != 0;
}

// A slot owns its candidates of higher id, a suffix of its list (ascending id); each entry's
// mirror is the same pair's entry in the partner's list.
void build_verlet_pairs(const GrainView& v, VerletList& list, VerletPairs& pairs, int32_t max_contacts) {
  const uint32_t n = v.n;
  const size_t entries = list.partner.size();
  const uint32_t* start = list.start.data();
  const uint32_t* partner = list.partner.data();
  pairs.own_begin.resize(n);
  uint32_t* own = pairs.own_begin.data();
#pragma omp parallel for schedule(static)
  for (int64_t s = 0; s < int64_t(n); ++s) {
    uint32_t k = start[s];
    while (k < start[s + 1] && v.id[partner[k]] < v.id[s]) ++k;
    own[s] = k;
  }
  pairs.mirror.resize(entries);
  uint32_t* mirror = pairs.mirror.data();
  int missing = 0;
#pragma omp parallel for schedule(static) reduction(|| : missing)
  for (int64_t s = 0; s < int64_t(n); ++s) {
    for (uint32_t k = start[s]; k < start[s + 1]; ++k) {
      const uint32_t t = partner[k];
      uint32_t q = start[t];
      while (q < start[t + 1] && partner[q] != uint32_t(s)) ++q;
      missing = missing || q == start[t + 1];
      mirror[k] = q;
    }
  }
  if (missing)  // verlet_candidate is symmetric: a one-sided candidate is a bug, not bad input
    throw RunError("the Verlet list holds a pair on one side only: use --neighbour-list cells");
  pairs.state.assign(entries, 0);
  pairs.d.resize(entries), pairs.f.resize(entries), pairs.tq.resize(entries);
  pairs.wall_state.assign(size_t(kMaxWalls) * n, 0);
  pairs.wall_d.resize(size_t(kMaxWalls) * n);
  const VerletListView l = list.view();
  const VerletPairsView pv = pairs.view();
  const uint32_t maxc = uint32_t(max_contacts);
#pragma omp parallel for schedule(static)
  for (int64_t s = 0; s < int64_t(n); ++s) verlet_load_history(uint32_t(s), v, l, pv, maxc);
  pairs.history_in_list = true;
}

void store_verlet_pair_history(const GrainView& v, VerletList& list, VerletPairs& pairs, int32_t max_contacts) {
  if (!pairs.history_in_list) return;
  const VerletListView l = list.view();
  const VerletPairsView pv = pairs.view();
  const uint32_t maxc = uint32_t(max_contacts);
#pragma omp parallel for schedule(static)
  for (int64_t s = 0; s < int64_t(v.n); ++s) verlet_store_history(uint32_t(s), v, l, pv, maxc);
}

// Pass 1 takes slots in chunks, and the pairs of a chunk in batches of lanes whose roots and
// quotients the CPU overlaps (any sizes give the same bits).
constexpr int64_t kPairChunk = 64;
constexpr int kPairLanes = 8;

uint32_t gather_pair_contacts(const GrainView& v, VerletList& list, VerletPairs& pairs, const CellGrid& grid,
                              const SimParams& p, const WallSet& walls, const SimParams* kick) {
  const VerletListView l = list.view();
  const VerletPairsView pv = pairs.view();
  uint32_t max_seen = 0;
#pragma omp parallel
  {
#pragma omp for schedule(static)
    for (int64_t c = 0; c < int64_t(v.n); c += kPairChunk)
      verlet_pair_pass<kPairLanes>(uint32_t(c), uint32_t(std::min<int64_t>(c + kPairChunk, v.n)), v, l, pv, grid, p,
                                   CpuPairBatch{});
      // (the implied barrier: every entry is written before any grain reads one)
#pragma omp for schedule(static) reduction(max : max_seen)
    for (int64_t s = 0; s < int64_t(v.n); ++s) {
      verlet_gather_pass(uint32_t(s), v, l, pv, p, walls);
      max_seen = std::max(max_seen, v.n_contacts[s]);
      if (kick != nullptr) finish_kick(uint32_t(s), v, *kick);
    }
  }
  return max_seen;
}

bool first_contact_overflow(const GrainView& v, int32_t max_contacts, SlotMask m, uint32_t* id, uint32_t* count) {
  for (uint32_t s = 0; s < v.n; ++s)
    if (m.has(s) && v.n_contacts[s] > uint32_t(max_contacts)) {
      *id = v.id[s];
      *count = v.n_contacts[s];
      return true;
    }
  return false;
}

}  // namespace tillsim
