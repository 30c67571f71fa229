// Multi-lane contact gather. A group of L lanes (one warp or a part of it) handles one grain:
//  1. lane c loads cell c of the 27 neighbour cells (neighbour_cell order); a shuffle scan of
//     the cell sizes flattens the candidate partners into one list in the serial gather's order
//     (cells in order, slots ascending), followed by the kMaxWalls planes; the lanes also copy
//     the grain's history column (the step before's rows) into shared memory, since the new rows
//     overwrite it in place;
//  2. rounds of L candidates: each lane tests one (pair_touching / wall_touching, cheap); a
//     ballot and a popc prefix append the touching ones, in candidate order, to a queue;
//  3. whenever L contacts are queued (and at the end), lane k evaluates queued contact k
//     (evaluate_pair / evaluate_wall: the physics of the serial gather) and writes its history
//     at rank count + k of the grain's column; then every lane adds the L results in queue order
//     via shuffles;
//  4. lane 0 ends the column's rows and stores the grain's sums and contact count.
// The sums thus run over the same terms in the same order as gather_contacts: bit-identical
// forces, torques, wall force and history, and the expensive contact law runs on packed lanes.
// The history rules (old rows up to the first kNoPartner, the lookup, the rows that fit, the
// entries needed) are BasicHistoryColumn's (history_column.h), over the shared copy.
#include "contact_overflow.cuh"
#include "cuda_check.cuh"
#include "gather_lanes.cuh"
#include "tillsim/physics/contact_gather.h"

namespace tillsim::gpu {
namespace {

constexpr int kLanesBlock = 128;
// Resident blocks per SM the kernel is compiled for (caps its registers): a tuning knob.
#ifndef TILLSIM_GATHER_LANES_MIN_BLOCKS
#define TILLSIM_GATHER_LANES_MIN_BLOCKS 4
#endif

// Shared memory per grain: the old history displacements (3 max_contacts Reals), then the words:
// cell first slots (27), exclusive prefix of the cell sizes (28), the contact queue (2 L), the old
// history partners (max_contacts); rounded to 16 bytes.
__host__ __device__ constexpr int group_words(int lanes, int32_t max_contacts) {
  return 2 * kNeighbourCells + 1 + 2 * lanes + max_contacts;
}
__host__ __device__ constexpr size_t group_bytes(int lanes, int32_t max_contacts) {
  return (3 * size_t(max_contacts) * sizeof(Real) + size_t(group_words(lanes, max_contacts)) * 4 + 15) / 16 * 16;
}

// The lanes of one group: lane index in the group, the group's first lane in the warp, its mask.
template <int L>
struct LaneGroup {
  int lane;
  int gbase;
  unsigned gmask;
};

// One group's part of the block's shared memory (group_bytes).
struct GroupShared {
  uint32_t* first;       // first slot of each neighbour cell
  uint32_t* prefix;      // candidate index of each cell's first slot, then the candidate count
  uint32_t* queue;       // touching candidates not evaluated yet (2 L)
  PackedColumnRows old;  // copy of the grain's history column: the step before's rows
};
template <int L>
__device__ __forceinline__ GroupShared group_shared(unsigned char* smem, int group, int32_t maxc) {
  Real* oldd = reinterpret_cast<Real*>(smem + size_t(group) * group_bytes(L, maxc));
  GroupShared sh;
  sh.first = reinterpret_cast<uint32_t*>(oldd + 3 * maxc);
  sh.prefix = sh.first + kNeighbourCells;
  sh.queue = sh.prefix + kNeighbourCells + 1;
  sh.old = PackedColumnRows{sh.queue + 2 * L, oldd};
  return sh;
}

// What every stage of a group's gather reads: the kernel's arguments, the group, its grain.
template <int L>
struct LaneContext {
  const GrainView& v;
  const CellGrid& grid;
  const SimParams& p;
  DeviceScalars* sc;
  LaneGroup<L> grp;
  GroupShared sh;
  TableColumnRows table;  // the grain's history column, where this step's rows go
  uint32_t s;             // the grain's slot
  Vec3 xi, vi, wi;
  Real ri;
  int32_t cx, cy, cz;  // its cell
};

// The history of the grain: the old rows in the shared copy (looked up, never moved), this
// step's contact count and the unmatched count (the same in every lane of the group).
using LaneColumn = BasicHistoryColumn<PackedColumnRows>;

// The running sums of the grain, in queue order (the same in every lane of the group).
struct LaneSums {
  Vec3 force{0, 0, 0}, torque{0, 0, 0};
  Real wall_fz = 0;
};

// 1. Lane c loads neighbour cell c: each cell's first slot and the exclusive prefix of the cell
// sizes (candidate index of its first slot). Returns the candidate pair count.
template <int L>
__device__ __forceinline__ uint32_t load_cells(const LaneContext<L>& x) {
  const int lane = x.grp.lane;
  uint32_t n_pairs = 0;
  for (int c0 = 0; c0 < kNeighbourCells; c0 += L) {
    const int c = c0 + lane;
    uint32_t start = 0, size = 0, cell = 0;
    if (c < kNeighbourCells && neighbour_cell(c, x.cx, x.cy, x.cz, x.grid, &cell)) {
      start = x.v.cell_start[cell];
      const uint32_t end = x.v.cell_end[cell];
      size = end > start ? end - start : 0;
    }
    uint32_t inc = size;
    for (int o = 1; o < L; o <<= 1) {
      const uint32_t y = __shfl_up_sync(x.grp.gmask, inc, o, L);
      if (lane >= o) inc += y;
    }
    if (c < kNeighbourCells) {
      x.sh.first[c] = start;
      x.sh.prefix[c] = n_pairs + inc - size;
    }
    n_pairs += __shfl_sync(x.grp.gmask, inc, L - 1, L);
  }
  if (lane == 0) x.sh.prefix[kNeighbourCells] = n_pairs;
  return n_pairs;
}

// 1. The lanes copy the grain's history column into shared memory, since this step's rows
// overwrite it in place.
template <int L>
__device__ __forceinline__ void copy_history(const LaneContext<L>& x) {
  for (int32_t k = x.grp.lane; k < x.p.max_contacts; k += L) x.sh.old.copy_from(x.table, uint32_t(k));
}

// 2. Whether candidate j (a pair in serial order, then the walls by index) touches the grain;
// *code: the slot of the partner, or kWallPartnerBase + the wall.
template <int L>
__device__ __forceinline__ bool test_candidate(const LaneContext<L>& x, uint32_t j, uint32_t n_pairs,
                                               uint32_t n_candidates, uint32_t* code) {
  bool touch = false;
  if (j < n_pairs) {
    int lo = 0, hi = kNeighbourCells;  // the cell c with prefix[c] <= j < prefix[c + 1]
    while (hi - lo > 1) {
      const int mid = (lo + hi) >> 1;
      if (x.sh.prefix[mid] <= j)
        lo = mid;
      else
        hi = mid;
    }
    const uint32_t t = x.sh.first[lo] + (j - x.sh.prefix[lo]);
    Vec3 d;
    Real dist2;
    touch = t != x.s && pair_touching(x.xi, x.ri, Vec3{x.v.x[t], x.v.y[t], x.v.z[t]}, x.v.r[t], x.grid, &d, &dist2);
    *code = t;
  } else if (j < n_candidates) {
    const uint32_t w = j - n_pairs;
    Real delta;
    touch = wall_touching(x.sc->walls.plane[w], x.xi, x.ri, &delta);
    *code = kWallPartnerBase + w;
  }
  return touch;
}

// 3. Lane k < m evaluates queued contact k (evaluate_pair / evaluate_wall: the physics of the
// serial gather) with its old row, and writes this step's row at its rank in the grain's column.
// *found: whether it had an old row (true for idle lanes).
template <int L>
__device__ __forceinline__ ContactOutcome evaluate_lane(const LaneContext<L>& x, const LaneColumn& hist, uint32_t m,
                                                        bool* found) {
  ContactOutcome o{};
  *found = true;
  if (uint32_t(x.grp.lane) < m) {
    const uint32_t code = x.sh.queue[x.grp.lane];
    uint32_t partner = code;
    if (code < kWallPartnerBase) {
      const uint32_t t = code;
      Vec3 d;
      Real dist2;
      const Real rj = x.v.r[t];
      (void)pair_touching(x.xi, x.ri, Vec3{x.v.x[t], x.v.y[t], x.v.z[t]}, rj, x.grid, &d, &dist2);
      partner = x.v.id[t];
      const Vec3 vj{x.v.vx[t], x.v.vy[t], x.v.vz[t]};
      const Vec3 wj{x.v.wx[t], x.v.wy[t], x.v.wz[t]};
      o = evaluate_pair(d, dist2, x.ri, rj, x.vi, x.wi, vj, wj, hist.lookup(partner, found), x.p);
    } else {
      const Plane& pl = x.sc->walls.plane[code - kWallPartnerBase];
      Real delta = 0;
      (void)wall_touching(pl, x.xi, x.ri, &delta);
      o = evaluate_wall(pl, delta, x.ri, x.vi, x.wi, hist.lookup(code, found), x.p);
    }
    hist.store_rank(x.table, hist.contacts + uint32_t(x.grp.lane), partner, o.delta_t);
  }
  return o;
}

// 3. Every lane adds the m results in queue order via shuffles.
template <int L>
__device__ __forceinline__ void sum_queue(const LaneContext<L>& x, const ContactOutcome& o, uint32_t m,
                                          LaneSums& sums) {
  const unsigned gmask = x.grp.gmask;
  for (uint32_t q = 0; q < m; ++q) {
    const int src = int(q);
    sums.force.x += __shfl_sync(gmask, o.force.x, src, L);
    sums.force.y += __shfl_sync(gmask, o.force.y, src, L);
    const Real fz = __shfl_sync(gmask, o.force.z, src, L);
    sums.force.z += fz;
    sums.torque.x += __shfl_sync(gmask, o.torque.x, src, L);
    sums.torque.y += __shfl_sync(gmask, o.torque.y, src, L);
    sums.torque.z += __shfl_sync(gmask, o.torque.z, src, L);
    if (x.sh.queue[q] == kWallPartnerBase + uint32_t(kWallTop)) sums.wall_fz -= fz;
  }
}

// 3. Evaluate the first m queued contacts (lane k: contact k), then sum them in queue order.
template <int L>
__device__ __forceinline__ void evaluate_queue(const LaneContext<L>& x, LaneColumn& hist, LaneSums& sums, uint32_t m) {
  bool found = true;
  const ContactOutcome o = evaluate_lane(x, hist, m, &found);
  hist.n_unmatched += uint32_t(__popc(__ballot_sync(x.grp.gmask, !found) & x.grp.gmask));
  sum_queue(x, o, m, sums);
  hist.contacts += m;
}

// 3. After the first L queued contacts are evaluated: the `rest` (< L) after them move to the
// front of the queue.
template <int L>
__device__ __forceinline__ void shift_queue(const LaneContext<L>& x, uint32_t rest) {
  const int lane = x.grp.lane;
  uint32_t keep = 0;
  if (uint32_t(lane) < rest) keep = x.sh.queue[L + lane];
  __syncwarp(x.grp.gmask);
  if (uint32_t(lane) < rest) x.sh.queue[lane] = keep;
  __syncwarp(x.grp.gmask);
}

// 2. Candidates in rounds of L: each lane tests one; a ballot and a popc prefix append the
// touching ones, in candidate order, to the queue; every L queued contacts are evaluated (3.),
// and the rest at the end.
template <int L>
__device__ __forceinline__ void walk_candidates(const LaneContext<L>& x, uint32_t n_pairs, LaneColumn& hist,
                                                LaneSums& sums) {
  const int lane = x.grp.lane;
  const uint32_t n_candidates = n_pairs + uint32_t(kMaxWalls);
  uint32_t queued = 0;
  for (uint32_t b = 0; b < n_candidates; b += L) {
    uint32_t code = 0;
    const bool touch = test_candidate(x, b + uint32_t(lane), n_pairs, n_candidates, &code);
    const unsigned hits = __ballot_sync(x.grp.gmask, touch) >> x.grp.gbase;
    if (touch) x.sh.queue[queued + uint32_t(__popc(hits & ((1u << lane) - 1u)))] = code;
    queued += uint32_t(__popc(hits));
    __syncwarp(x.grp.gmask);
    if (queued >= uint32_t(L)) {
      evaluate_queue(x, hist, sums, L);
      const uint32_t rest = queued - uint32_t(L);  // < L
      shift_queue(x, rest);
      queued = rest;
    }
  }
  if (queued > 0) evaluate_queue(x, hist, sums, queued);
}

// 4. Lane 0: the end of the new rows, the sums, the contact count and the overflow record.
template <int L>
__device__ __forceinline__ void write_grain(const LaneContext<L>& x, const LaneColumn& hist, const LaneSums& sums) {
  if (x.grp.lane != 0) return;
  const GrainView& v = x.v;
  const uint32_t s = x.s;
  hist.end_rows(x.table, hist.contacts);
  v.fx[s] = sums.force.x;
  v.fy[s] = sums.force.y;
  v.fz[s] = sums.force.z;
  v.tx[s] = sums.torque.x;
  v.ty[s] = sums.torque.y;
  v.tz[s] = sums.torque.z;
  v.n_contacts[s] = contact_count_or_overflow(hist.contacts, hist.needed(), x.p.max_contacts);
  v.wall_fz[s] = sums.wall_fz;
  record_contact_overflow(x.sc, v.id[s], v.n_contacts[s], x.p.max_contacts);
}

template <int L>
__global__ void __launch_bounds__(kLanesBlock, TILLSIM_GATHER_LANES_MIN_BLOCKS)
    gather_lanes_kernel(GrainView v, CellGrid grid, SimParams p, DeviceScalars* sc) {
  static_assert(L == 8 || L == 16 || L == 32, "lane groups are 8, 16 or 32 lanes of one warp");
  constexpr int kGroups = kLanesBlock / L;
  extern __shared__ __align__(16) unsigned char lanes_smem[];
  const int lane = int(threadIdx.x) % L;
  const int group = int(threadIdx.x) / L;
  const uint32_t s = blockIdx.x * uint32_t(kGroups) + uint32_t(group);
  if (s >= v.n) return;  // the whole group leaves together
  const int gbase = int(threadIdx.x % 32u) - lane;
  const LaneGroup<L> grp{lane, gbase, L == 32 ? 0xFFFFFFFFu : ((1u << L) - 1u) << gbase};
  const GroupShared sh = group_shared<L>(lanes_smem, group, p.max_contacts);
  const TableColumnRows table(v, v.h_col[s]);  // this grain's history column
  const Vec3 xi{v.x[s], v.y[s], v.z[s]};
  const Vec3 vi{v.vx[s], v.vy[s], v.vz[s]};
  const Vec3 wi{v.wx[s], v.wy[s], v.wz[s]};
  const Real ri = v.r[s];
  const int32_t cx = cell_coord(xi.x, grid.origin.x, grid.inv_size.x, grid.nx);
  const int32_t cy = cell_coord(xi.y, grid.origin.y, grid.inv_size.y, grid.ny);
  const int32_t cz = cell_coord(xi.z, grid.origin.z, grid.inv_size.z, grid.nz);
  const LaneContext<L> x{v, grid, p, sc, grp, sh, table, s, xi, vi, wi, ri, cx, cy, cz};

  const uint32_t n_pairs = load_cells(x);
  copy_history(x);
  __syncwarp(grp.gmask);
  LaneColumn hist(sh.old, p.max_contacts);  // the step before's rows: up to the first kNoPartner
  LaneSums sums;
  walk_candidates(x, n_pairs, hist, sums);
  write_grain(x, hist, sums);
}

template <int L>
void launch(const GrainView& v, const CellGrid& grid, const SimParams& p, DeviceScalars* sc, cudaStream_t stream) {
  constexpr uint32_t kGroups = kLanesBlock / L;
  const unsigned blocks = (v.n + kGroups - 1) / kGroups;
  gather_lanes_kernel<L><<<blocks, kLanesBlock, gather_lanes_shared_bytes(L, p.max_contacts), stream>>>(v, grid, p, sc);
  TILLSIM_CUDA_CHECK_LAUNCH("gather_lanes_kernel");
}

}  // namespace

bool gather_lanes_supported(int lanes) { return lanes == 8 || lanes == 16 || lanes == 32; }

size_t gather_lanes_shared_bytes(int lanes, int32_t max_contacts) {
  return size_t(kLanesBlock / lanes) * group_bytes(lanes, max_contacts);
}

void launch_gather_lanes(int lanes, const GrainView& v, const CellGrid& grid, const SimParams& p, DeviceScalars* sc,
                         cudaStream_t stream) {
  if (v.n == 0) return;
  switch (lanes) {
    case 8:
      launch<8>(v, grid, p, sc, stream);
      break;
    case 16:
      launch<16>(v, grid, p, sc, stream);
      break;
    default:
      launch<32>(v, grid, p, sc, stream);
      break;
  }
}

}  // namespace tillsim::gpu
