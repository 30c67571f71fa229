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
//     via shuffles.
// The sums thus run over the same terms in the same order as gather_contacts: bit-identical
// forces, torques, wall force and history, and the expensive contact law runs on packed lanes.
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

template <int L>
__global__ void __launch_bounds__(kLanesBlock, TILLSIM_GATHER_LANES_MIN_BLOCKS) gather_lanes_kernel(GrainView v, CellGrid grid, SimParams p,
                                                                                                    DeviceScalars* sc) {
  static_assert(L == 8 || L == 16 || L == 32, "lane groups are 8, 16 or 32 lanes of one warp");
  constexpr int kGroups = kLanesBlock / L;
  extern __shared__ __align__(16) unsigned char lanes_smem[];
  const int lane = int(threadIdx.x) % L;
  const int group = int(threadIdx.x) / L;
  const uint32_t s = blockIdx.x * uint32_t(kGroups) + uint32_t(group);
  if (s >= v.n) return;  // the whole group leaves together
  const int gbase = int(threadIdx.x % 32u) - lane;
  const unsigned gmask = L == 32 ? 0xFFFFFFFFu : ((1u << L) - 1u) << gbase;
  const uint32_t n = v.n;
  const int32_t maxc = p.max_contacts;
  Real* oldd = reinterpret_cast<Real*>(lanes_smem + size_t(group) * group_bytes(L, maxc));
  uint32_t* first = reinterpret_cast<uint32_t*>(oldd + 3 * maxc);
  uint32_t* prefix = first + kNeighbourCells;
  uint32_t* queue = prefix + kNeighbourCells + 1;
  uint32_t* oldp = queue + 2 * L;

  const uint32_t col = v.h_row[s];  // this grain's history column
  const Vec3 xi{v.x[s], v.y[s], v.z[s]};
  const Vec3 vi{v.vx[s], v.vy[s], v.vz[s]};
  const Vec3 wi{v.wx[s], v.wy[s], v.wz[s]};
  const Real ri = v.r[s];
  const int32_t cx = cell_coord(xi.x, grid.origin.x, grid.inv_size.x, grid.nx);
  const int32_t cy = cell_coord(xi.y, grid.origin.y, grid.inv_size.y, grid.ny);
  const int32_t cz = cell_coord(xi.z, grid.origin.z, grid.inv_size.z, grid.nz);

  // 1. Cells and their exclusive prefix (candidate index of each cell's first slot).
  uint32_t n_pairs = 0;
  for (int c0 = 0; c0 < kNeighbourCells; c0 += L) {
    const int c = c0 + lane;
    uint32_t start = 0, size = 0, cell = 0;
    if (c < kNeighbourCells && neighbour_cell(c, cx, cy, cz, grid, &cell)) {
      start = v.cell_start[cell];
      const uint32_t end = v.cell_end[cell];
      size = end > start ? end - start : 0;
    }
    uint32_t inc = size;
    for (int o = 1; o < L; o <<= 1) {
      const uint32_t y = __shfl_up_sync(gmask, inc, o, L);
      if (lane >= o) inc += y;
    }
    if (c < kNeighbourCells) {
      first[c] = start;
      prefix[c] = n_pairs + inc - size;
    }
    n_pairs += __shfl_sync(gmask, inc, L - 1, L);
  }
  if (lane == 0) prefix[kNeighbourCells] = n_pairs;
  for (int32_t k = lane; k < maxc; k += L) {
    const uint64_t e = uint64_t(k) * n + col;
    const uint32_t q = v.h_partner[e];
    oldp[k] = q;
    if (q != kNoPartner) oldd[3 * k] = v.h_dx[e], oldd[3 * k + 1] = v.h_dy[e], oldd[3 * k + 2] = v.h_dz[e];
  }
  __syncwarp(gmask);
  int32_t n_old = 0;  // the step before's rows: up to the first kNoPartner (HistoryColumn)
  while (n_old < maxc && oldp[n_old] != kNoPartner) ++n_old;

  // The old row of a partner, from the copy in shared memory (HistoryColumn::take's result).
  auto old_history = [&](uint32_t partner, bool* found) -> Vec3 {
    for (int32_t k = 0; k < n_old; ++k)
      if (oldp[k] == partner) {
        *found = true;
        return {oldd[3 * k], oldd[3 * k + 1], oldd[3 * k + 2]};
      }
    *found = false;
    return {0, 0, 0};
  };

  uint32_t count = 0;  // contacts summed so far (may exceed max_contacts: overflow)
  uint32_t unmatched = 0;  // contacts with no old row (HistoryColumn::n_unmatched)
  Vec3 force{0, 0, 0}, torque{0, 0, 0};
  Real wall_fz = 0;
  // 3. Evaluate the first m queued contacts (lane k: contact k), then sum them in queue order.
  auto evaluate_queue = [&](uint32_t m) {
    ContactOutcome o{};
    bool found = true;
    if (uint32_t(lane) < m) {
      const uint32_t code = queue[lane];
      uint32_t partner = code;
      if (code < kWallPartnerBase) {
        const uint32_t t = code;
        Vec3 d;
        Real dist2;
        const Real rj = v.r[t];
        (void)pair_touching(xi, ri, Vec3{v.x[t], v.y[t], v.z[t]}, rj, grid, &d, &dist2);
        partner = v.id[t];
        const Vec3 vj{v.vx[t], v.vy[t], v.vz[t]};
        const Vec3 wj{v.wx[t], v.wy[t], v.wz[t]};
        o = evaluate_pair(d, dist2, ri, rj, vi, wi, vj, wj, old_history(partner, &found), p);
      } else {
        const Plane& pl = sc->walls.plane[code - kWallPartnerBase];
        Real delta = 0;
        (void)wall_touching(pl, xi, ri, &delta);
        o = evaluate_wall(pl, delta, ri, vi, wi, old_history(code, &found), p);
      }
      const uint32_t rank = count + uint32_t(lane);
      if (rank < uint32_t(maxc)) {
        const uint64_t e = uint64_t(rank) * n + col;
        v.h_partner[e] = partner;
        v.h_dx[e] = o.delta_t.x;
        v.h_dy[e] = o.delta_t.y;
        v.h_dz[e] = o.delta_t.z;
      }
    }
    unmatched += uint32_t(__popc(__ballot_sync(gmask, !found) & gmask));
    for (uint32_t q = 0; q < m; ++q) {
      const int src = int(q);
      force.x += __shfl_sync(gmask, o.force.x, src, L);
      force.y += __shfl_sync(gmask, o.force.y, src, L);
      const Real fz = __shfl_sync(gmask, o.force.z, src, L);
      force.z += fz;
      torque.x += __shfl_sync(gmask, o.torque.x, src, L);
      torque.y += __shfl_sync(gmask, o.torque.y, src, L);
      torque.z += __shfl_sync(gmask, o.torque.z, src, L);
      if (queue[q] == kWallPartnerBase + uint32_t(kWallTop)) wall_fz -= fz;
    }
    count += m;
  };

  // 2. Candidates in rounds of L: pairs in serial order, then the walls by index.
  const uint32_t n_candidates = n_pairs + uint32_t(kMaxWalls);
  uint32_t queued = 0;
  for (uint32_t b = 0; b < n_candidates; b += L) {
    const uint32_t j = b + uint32_t(lane);
    uint32_t code = 0;
    bool touch = false;
    if (j < n_pairs) {
      int lo = 0, hi = kNeighbourCells;  // the cell c with prefix[c] <= j < prefix[c + 1]
      while (hi - lo > 1) {
        const int mid = (lo + hi) >> 1;
        if (prefix[mid] <= j) lo = mid; else hi = mid;
      }
      const uint32_t t = first[lo] + (j - prefix[lo]);
      Vec3 d;
      Real dist2;
      touch = t != s && pair_touching(xi, ri, Vec3{v.x[t], v.y[t], v.z[t]}, v.r[t], grid, &d, &dist2);
      code = t;
    } else if (j < n_candidates) {
      const uint32_t w = j - n_pairs;
      Real delta;
      touch = wall_touching(sc->walls.plane[w], xi, ri, &delta);
      code = kWallPartnerBase + w;
    }
    const unsigned hits = __ballot_sync(gmask, touch) >> gbase;
    if (touch) queue[queued + uint32_t(__popc(hits & ((1u << lane) - 1u)))] = code;
    queued += uint32_t(__popc(hits));
    __syncwarp(gmask);
    if (queued >= uint32_t(L)) {
      evaluate_queue(L);
      const uint32_t rest = queued - uint32_t(L);  // < L: move it to the front
      uint32_t keep = 0;
      if (uint32_t(lane) < rest) keep = queue[L + lane];
      __syncwarp(gmask);
      if (uint32_t(lane) < rest) queue[lane] = keep;
      __syncwarp(gmask);
      queued = rest;
    }
  }
  if (queued > 0) evaluate_queue(queued);

  if (lane == 0) {
    if (count < uint32_t(maxc)) v.h_partner[uint64_t(count) * n + col] = kNoPartner;
    v.fx[s] = force.x;
    v.fy[s] = force.y;
    v.fz[s] = force.z;
    v.tx[s] = torque.x;
    v.ty[s] = torque.y;
    v.tz[s] = torque.z;
    v.n_contacts[s] = contact_count_or_overflow(count, uint32_t(n_old) + unmatched, maxc);
    v.wall_fz[s] = wall_fz;
    record_contact_overflow(sc, v.id[s], v.n_contacts[s], maxc);
  }
}

template <int L>
void launch(const GrainView& v, const CellGrid& grid, const SimParams& p, DeviceScalars* sc, cudaStream_t stream) {
  constexpr uint32_t kGroups = kLanesBlock / L;
  const unsigned blocks = (v.n + kGroups - 1) / kGroups;
  gather_lanes_kernel<L><<<blocks, kLanesBlock, gather_lanes_shared_bytes(L, p.max_contacts), stream>>>(
      v, grid, p, sc);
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
    case 8: launch<8>(v, grid, p, sc, stream); break;
    case 16: launch<16>(v, grid, p, sc, stream); break;
    default: launch<32>(v, grid, p, sc, stream); break;
  }
}

}  // namespace tillsim::gpu
