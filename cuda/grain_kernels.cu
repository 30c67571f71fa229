#include <type_traits>

#include "contact_overflow.cuh"
#include "cuda_check.cuh"
#include "grain_kernels.cuh"
#include "tillsim/physics/clock.h"
#include "tillsim/physics/contact_gather.h"
#include "tillsim/physics/integrator.h"
#include "tillsim/physics/verlet_list.h"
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

// kCheck (the Verlet list): also sets *rebuild = 1 when the grain has moved more than half the
// skin since the list's build (every writer stores 1: order-free, like the CPU's OR).
template <bool kCheck>
__global__ void kick_drift_keys_kernel(GrainView v, SimParams p, CellGrid grid, int32_t id_bits, bool finish_first,
                                       unsigned long long* keys, uint32_t* slots, VerletListView list,
                                       Real half_skin2, uint32_t* rebuild) {
  const uint32_t s = blockIdx.x * blockDim.x + threadIdx.x;
  if (s >= v.n) return;
  if (finish_first) finish_kick(s, v, p);
  kick_drift(s, v, p);
  keys[s] = cell_sort_key(cell_of(Vec3{v.x[s], v.y[s], v.z[s]}, grid), v.id[s], id_bits);
  slots[s] = s;
  if constexpr (kCheck) {
    if (verlet_moved_too_far(s, v, list, grid, half_skin2)) *rebuild = 1u;
  }
}

__global__ void __launch_bounds__(kBlock, TILLSIM_GATHER_MIN_BLOCKS)
    gather_kernel(GrainView v, CellGrid grid, SimParams p, DeviceScalars* sc) {
  const uint32_t s = blockIdx.x * blockDim.x + threadIdx.x;
  if (s >= v.n) return;
  gather_contacts(s, v, grid, p, sc->walls);
  record_contact_overflow(sc, v.id[s], v.n_contacts[s], p.max_contacts);
}

// One row of the history table, gathered into slot order: out[s] = row[h_col[s]].
template <typename T>
__global__ void gather_row_kernel(const T* row, const uint32_t* h_col, uint32_t n, T* out) {
  const uint32_t s = blockIdx.x * blockDim.x + threadIdx.x;
  if (s < n) out[s] = row[h_col[s]];
}

__global__ void identity_kernel(uint32_t* h_col, uint32_t n) {
  const uint32_t s = blockIdx.x * blockDim.x + threadIdx.x;
  if (s < n) h_col[s] = s;
}

__global__ void finish_kick_kernel(GrainView v, SimParams p) {
  const uint32_t s = blockIdx.x * blockDim.x + threadIdx.x;
  if (s >= v.n) return;
  finish_kick(s, v, p);
}

__global__ void top_wall_kernel(DeviceScalars* sc, SimParams p, bool second_half, bool first_half) {
  const Real area = p.domain.length.x * p.domain.length.y;
  TopWall w = sc->top;
  double t = sc->t;
  if (second_half) {
    sc->step += 1;
    t = clock_step(t, p.dt);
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
  kick_drift_keys_kernel<false>
      <<<blocks_for(v.n), kBlock, 0, stream>>>(v, p, grid, id_bits, finish_first, keys, slots, {}, 0, nullptr);
  TILLSIM_CUDA_CHECK_LAUNCH("kick_drift_keys_kernel");
}

void launch_kick_drift_keys_check(const GrainView& v, const SimParams& p, const CellGrid& grid, int32_t id_bits,
                                  bool finish_first, unsigned long long* keys, uint32_t* slots,
                                  const VerletListView& list, Real half_skin2, uint32_t* rebuild,
                                  cudaStream_t stream) {
  if (v.n == 0) return;
  kick_drift_keys_kernel<true><<<blocks_for(v.n), kBlock, 0, stream>>>(v, p, grid, id_bits, finish_first, keys, slots,
                                                                       list, half_skin2, rebuild);
  TILLSIM_CUDA_CHECK_LAUNCH("kick_drift_keys_kernel");
}

void launch_gather(const GrainView& v, const CellGrid& grid, const SimParams& p, DeviceScalars* sc,
                   cudaStream_t stream) {
  if (v.n == 0) return;
  gather_kernel<<<blocks_for(v.n), kBlock, 0, stream>>>(v, grid, p, sc);
  TILLSIM_CUDA_CHECK_LAUNCH("gather_kernel");
}

void launch_compact_history(const GrainView& v, int32_t max_contacts, Real* scratch, cudaStream_t stream) {
  const uint32_t n = v.n;
  if (n == 0) return;
  auto row = [&](auto* table, int32_t k) {
    using T = std::remove_pointer_t<decltype(table)>;
    T* r = table + uint64_t(k) * n;
    T* tmp = reinterpret_cast<T*>(scratch);  // sizeof(T) <= sizeof(Real)
    gather_row_kernel<T><<<blocks_for(n), kBlock, 0, stream>>>(r, v.h_col, n, tmp);
    TILLSIM_CUDA_CHECK_LAUNCH("gather_row_kernel");
    TILLSIM_CUDA_CHECK(cudaMemcpyAsync(r, tmp, sizeof(T) * n, cudaMemcpyDeviceToDevice, stream));
  };
  for (int32_t k = 0; k < max_contacts; ++k) {
    row(v.h_partner, k);
    row(v.h_dx, k);
    row(v.h_dy, k);
    row(v.h_dz, k);
  }
  identity_kernel<<<blocks_for(n), kBlock, 0, stream>>>(v.h_col, n);
  TILLSIM_CUDA_CHECK_LAUNCH("identity_kernel");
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
