#include "cpu_stages.h"

#include <algorithm>
#include <string>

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
