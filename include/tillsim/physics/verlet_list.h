// Neighbour list with a skin (a Verlet list): the contact candidates of every grain, found by the
// 27-cell walk once and reused while no grain has moved more than half the skin since.
//
// The algorithm, in the order a backend runs it each step (after the drift, before the gather):
// 1. Rebuild decision: a grain has moved too far when |min_image(x - x0)|^2 > (skin/2)^2, x0 its
//    position at the last build (verlet_moved_too_far). The list is rebuilt when any grain has
//    (an OR over grains, exact and order-free; a NaN position counts as too far), when there is
//    no list yet, or when the caller forces it (the fluid's grain -> grid steps need fresh cells).
// 2. Build: the cell sort and bin on a grid of cells at least 2 r_max + skin wide, then per grain
//    the number of candidates (verlet_count_candidates), their offsets by an exclusive prefix sum
//    in slot order, and the candidates themselves (verlet_fill_candidates): every other grain
//    within r_i + r_j + skin, found by the 27-cell walk and stored as slots in ascending partner
//    id. The positions x0 are copied at the same time.
// 3. Gather (gather_contacts_listed): the candidates in list order (ascending partner id), each
//    tested with pair_touching and evaluated with evaluate_pair and the grain's HistoryColumn
//    exactly as in gather_contacts, then the walls by index.
// 4. The top-wall force: the grains' terms in id order, in the fixed chunked shape of
//    verlet_chunk_sum / verlet_sum_of_chunks (the same bits on every backend).
// Why it finds every contact: a pair left out at the build was at least r_i + r_j + skin apart;
// each grain has moved at most skin/2 since, so it is still at least r_i + r_j apart and does not
// touch. (Round-off of a few ulp of the positions is not covered; it is far below any skin.)
// Why ascending partner id: the order of the force sum and of the history rows is then a function
// of the current state alone, not of when the list was last built, so a restarted run (which
// builds its list at once) gives the bits of the uninterrupted one, and so does any skin.
// The sums differ from the cell walk's (whose order is cell by cell) only by round-off.
#pragma once
#include "tillsim/physics/contact_gather.h"

namespace tillsim {

// The list of a backend: grain in slot s has candidates partner[start[s] .. start[s + 1]), slots of
// the other grains in ascending id order; x0, y0, z0 its position at the build (m), slot order.
// Slots do not change between builds (the cell sort runs only at a build).
struct VerletListView {
  const uint32_t* start;     // n + 1 offsets
  uint32_t* partner;         // start[n] candidate slots
  const Real *x0, *y0, *z0;  // m
};

// Whether grain j (at xj, radius rj) is a candidate of grain i: their surfaces closer than the
// skin (half_skin = skin/2, m), i.e. pair_touching with both radii grown by half the skin.
TILLSIM_HD inline bool verlet_candidate(Vec3 xi, Real ri, Vec3 xj, Real rj, const CellGrid& grid, Real half_skin) {
  Vec3 d;
  Real dist2;
  return pair_touching(xi, ri + half_skin, xj, rj + half_skin, grid, &d, &dist2);
}

// Calls f(t) for every candidate slot t of slot s, in the 27-cell walk's order (as gather_contacts).
template <class F>
TILLSIM_HD inline void verlet_walk(uint32_t s, const GrainView& g, const CellGrid& grid, Real half_skin, F&& f) {
  const Vec3 xi{g.x[s], g.y[s], g.z[s]};
  const Real ri = g.r[s];
  const int32_t cx = cell_coord(xi.x, grid.origin.x, grid.inv_size.x, grid.nx);
  const int32_t cy = cell_coord(xi.y, grid.origin.y, grid.inv_size.y, grid.ny);
  const int32_t cz = cell_coord(xi.z, grid.origin.z, grid.inv_size.z, grid.nz);
  for (int32_t nc = 0; nc < kNeighbourCells; ++nc) {
    uint32_t c = 0;
    if (!neighbour_cell(nc, cx, cy, cz, grid, &c)) continue;
    const uint32_t end = g.cell_end[c];
    for (uint32_t t = g.cell_start[c]; t < end; ++t)
      if (t != s && verlet_candidate(xi, ri, Vec3{g.x[t], g.y[t], g.z[t]}, g.r[t], grid, half_skin)) f(t);
  }
}

// Build, first pass: the number of candidates of slot s (needs the cell bounds of a fresh bin).
TILLSIM_HD inline uint32_t verlet_count_candidates(uint32_t s, const GrainView& g, const CellGrid& grid,
                                                   Real half_skin) {
  uint32_t count = 0;
  verlet_walk(s, g, grid, half_skin, [&](uint32_t) { ++count; });
  return count;
}

// Build, second pass: the candidates of slot s into out[0 .. count) in ascending partner id (an
// insertion sort: a grain has some ten to thirty candidates).
TILLSIM_HD inline void verlet_fill_candidates(uint32_t s, const GrainView& g, const CellGrid& grid, Real half_skin,
                                              uint32_t* out) {
  uint32_t m = 0;
  verlet_walk(s, g, grid, half_skin, [&](uint32_t t) {
    const uint32_t id = g.id[t];
    uint32_t k = m++;
    for (; k > 0 && g.id[out[k - 1]] > id; --k) out[k] = out[k - 1];
    out[k] = t;
  });
}

// The room a backend reserves for the candidates, per grain, when it sizes the list before the
// first build (memory estimates; the CUDA backend's buffer is at least this or twice the count of
// its first build). A dense packing with a skin of 0.1 d has some 8 to 20 candidates per grain.
constexpr uint32_t kVerletRoomPerGrain = 32;

// The top-wall force of the Verlet path: every grain's wall_fz in id order (by_id[0 .. n)), summed
// in one fixed shape that the CPU runs in two loops and a GPU in two short kernels, with the same
// bits: chunks of verlet_sum_chunk(n) consecutive ids, each summed in order from +0
// (verlet_chunk_sum), then the chunk sums in order (verlet_sum_of_chunks). A function of the state
// alone, as the list's force sums are. The chunk is the power of two >= 64 nearest above sqrt(n),
// so both passes are short (1e4 grains: 79 chunks of 128; 1e6: 977 of 1024).
TILLSIM_HD inline uint32_t verlet_sum_chunk(uint32_t n) {
  uint32_t c = 64;
  while (c < 65536u && uint64_t(c) * c < n) c *= 2;
  return c;
}
TILLSIM_HD inline uint32_t verlet_sum_chunks(uint32_t n) {
  const uint32_t c = verlet_sum_chunk(n);
  return uint32_t((uint64_t(n) + c - 1) / c);
}
TILLSIM_HD inline Real verlet_chunk_sum(const Real* by_id, uint32_t n, uint32_t chunk) {
  const uint32_t c = verlet_sum_chunk(n);
  const uint64_t b = uint64_t(chunk) * c, e = b + c < n ? b + c : n;
  Real s = 0;
  for (uint64_t i = b; i < e; ++i) s += by_id[i];
  return s;
}
TILLSIM_HD inline Real verlet_sum_of_chunks(const Real* partial, uint32_t chunks) {
  Real s = 0;
  for (uint32_t b = 0; b < chunks; ++b) s += partial[b];
  return s;
}
// The same sum from the nonzero terms alone (host), as (id, term) pairs in ascending id, as a
// decomposed run gathers them: a zero term changes no bit (x + 0 = x, and a sum begun at +0 is
// never -0), and an empty chunk adds +0.
template <class IdTerm>
inline Real verlet_sum_of_nonzero_terms(const IdTerm* parts, size_t count, uint32_t n) {
  const uint32_t c = verlet_sum_chunk(n);
  Real s = 0, partial = 0;
  for (size_t k = 0; k < count; ++k) {
    partial += parts[k].second;
    if (k + 1 == count || parts[k + 1].first / c != parts[k].first / c) {
      s += partial;  // the chunk's sum, in chunk order
      partial = 0;
    }
  }
  return s;
}

// Rebuild decision of slot s: true when it has moved more than half the skin since the build
// (squared, so no square root; NaN counts as too far). half_skin2 = (skin/2)^2, m^2.
TILLSIM_HD inline bool verlet_moved_too_far(uint32_t s, const GrainView& g, const VerletListView& list,
                                            const CellGrid& grid, Real half_skin2) {
  const Vec3 d = min_image(Vec3{g.x[s] - list.x0[s], g.y[s] - list.y0[s], g.z[s] - list.z0[s]}, grid);
  return !(dot(d, d) <= half_skin2);
}

// gather_contacts over the list: the same outputs (force, torque, n_contacts, wall_fz, the history
// column of slot s) from the same pair and wall functions; the sum runs over the touching
// candidates in ascending partner id, then the walls by index.
TILLSIM_HD inline void gather_contacts_listed(uint32_t s, const GrainView& g, const VerletListView& list,
                                              const CellGrid& grid, const SimParams& p, const WallSet& walls) {
  GrainGather gg(s, g, p.max_contacts);
  const uint32_t end = list.start[s + 1];
  for (uint32_t k = list.start[s]; k < end; ++k) gg.candidate(list.partner[k], g, grid, p);
  gg.walls(walls, p);
  gg.store(g, p);
}

}  // namespace tillsim
