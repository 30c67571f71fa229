#include "contact_overflow.cuh"
#include "cuda_check.cuh"
#include "grain_kernels.cuh"
#include "tillsim/physics/contact_gather.h"
#include "tillsim/physics/integrator.h"
#include "tillsim/physics/walls.h"

namespace tillsim::gpu {
namespace {

constexpr int kBlock = 128;
// Resident blocks per SM the gather kernel is compiled for (caps its registers): a tuning knob.
#ifndef TILLSIM_GATHER_MIN_BLOCKS
#define TILLSIM_GATHER_MIN_BLOCKS 6  // 80 registers, small spills: 9 % faster at 1e6 grains on H100
#endif

inline unsigned blocks_for(uint32_t n) { return (n + kBlock - 1) / kBlock; }

__global__ void cell_keys_kernel(GrainView v, CellGrid grid, int32_t id_bits, unsigned long long* keys,
                                 uint32_t* slots) {
  const uint32_t s = blockIdx.x * blockDim.x + threadIdx.x;
  if (s >= v.n) return;
  keys[s] = cell_sort_key(cell_of(Vec3{v.x[s], v.y[s], v.z[s]}, grid), v.id[s], id_bits);
  slots[s] = s;
}

__global__ void kick_drift_keys_kernel(GrainView v, SimParams p, CellGrid grid, int32_t id_bits, bool finish_first,
                                       unsigned long long* keys, uint32_t* slots) {
  const uint32_t s = blockIdx.x * blockDim.x + threadIdx.x;
  if (s >= v.n) return;
  if (finish_first) finish_kick(s, v, p);
  kick_drift(s, v, p);
  keys[s] = cell_sort_key(cell_of(Vec3{v.x[s], v.y[s], v.z[s]}, grid), v.id[s], id_bits);
  slots[s] = s;
}

// The history table of slot s seen at the slot the grain had before the sort: find_history reads
// entry k of slot s at k * n + s, so the base pointers are offset by order[s] - s. The history
// thereby moves with its grain without a copy.
__device__ inline HistoryView history_before_sort(const HistoryView& old, uint32_t s, uint32_t from) {
  const ptrdiff_t d = ptrdiff_t(from) - ptrdiff_t(s);
  return {old.partner + d, old.dx + d, old.dy + d, old.dz + d};
}

__global__ void __launch_bounds__(kBlock, TILLSIM_GATHER_MIN_BLOCKS) gather_kernel(GrainView v, HistoryView old, const uint32_t* order,
                                                        CellGrid grid, SimParams p, DeviceScalars* sc) {
  const uint32_t s = blockIdx.x * blockDim.x + threadIdx.x;
  if (s >= v.n) return;
  gather_contacts(s, v, history_before_sort(old, s, order[s]), grid, p, sc->walls);
  record_contact_overflow(sc, v.id[s], v.n_contacts[s], p.max_contacts);
}

__global__ void finish_kick_kernel(GrainView v, SimParams p) {
  const uint32_t s = blockIdx.x * blockDim.x + threadIdx.x;
  if (s >= v.n) return;
  finish_kick(s, v, p);
}

__global__ void top_wall_kernel(DeviceScalars* sc, SimParams p, bool second_half, bool first_half) {
  const Real area = p.domain.length.x * p.domain.length.y;
  TopWall w = sc->top;
  Real t = sc->t;
  if (second_half) {
    sc->step += 1;
    t += p.dt;
    top_wall_half_kick(w, t, area, Real(0.5) * p.dt);
  }
  if (first_half) {
    top_wall_half_kick(w, t, area, Real(0.5) * p.dt);
    top_wall_drift(w, p.dt);
  }
  sc->t = t;
  sc->top = w;
  p.top = w;
  sc->walls = make_walls(p);
}

}  // namespace

void launch_cell_keys(const GrainView& v, const CellGrid& grid, int32_t id_bits, unsigned long long* keys,
                      uint32_t* slots, cudaStream_t stream) {
  if (v.n == 0) return;
  cell_keys_kernel<<<blocks_for(v.n), kBlock, 0, stream>>>(v, grid, id_bits, keys, slots);
  TILLSIM_CUDA_CHECK_LAUNCH("cell_keys_kernel");
}

void launch_kick_drift_keys(const GrainView& v, const SimParams& p, const CellGrid& grid, int32_t id_bits,
                            bool finish_first, unsigned long long* keys, uint32_t* slots, cudaStream_t stream) {
  if (v.n == 0) return;
  kick_drift_keys_kernel<<<blocks_for(v.n), kBlock, 0, stream>>>(v, p, grid, id_bits, finish_first, keys, slots);
  TILLSIM_CUDA_CHECK_LAUNCH("kick_drift_keys_kernel");
}

void launch_gather(const GrainView& v, const HistoryView& old, const uint32_t* order, const CellGrid& grid,
                   const SimParams& p, DeviceScalars* sc, cudaStream_t stream) {
  if (v.n == 0) return;
  gather_kernel<<<blocks_for(v.n), kBlock, 0, stream>>>(v, old, order, grid, p, sc);
  TILLSIM_CUDA_CHECK_LAUNCH("gather_kernel");
}

void launch_finish_kick(const GrainView& v, const SimParams& p, cudaStream_t stream) {
  if (v.n == 0) return;
  finish_kick_kernel<<<blocks_for(v.n), kBlock, 0, stream>>>(v, p);
  TILLSIM_CUDA_CHECK_LAUNCH("finish_kick_kernel");
}

void launch_top_wall(DeviceScalars* sc, const SimParams& p, bool second_half, bool first_half, cudaStream_t stream) {
  top_wall_kernel<<<1, 1, 0, stream>>>(sc, p, second_half, first_half);
  TILLSIM_CUDA_CHECK_LAUNCH("top_wall_kernel");
}

void launch_make_walls(DeviceScalars* sc, const SimParams& p, cudaStream_t stream) {
  launch_top_wall(sc, p, false, false, stream);
}

}  // namespace tillsim::gpu
