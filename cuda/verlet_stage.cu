#include <algorithm>

#include "block_scan.cuh"
#include "contact_overflow.cuh"
#include "cuda_check.cuh"
#include "verlet_stage.cuh"

namespace tillsim::gpu {
namespace {

constexpr int kBlock = 128;
inline unsigned blocks_for(uint64_t n) { return unsigned((n + kBlock - 1) / kBlock); }

__global__ void count_kernel(GrainView v, CellGrid grid, Real half_skin, uint32_t* counts, const VerletFlags* f) {
  const uint32_t s = blockIdx.x * blockDim.x + threadIdx.x;
  if (s >= v.n || f->rebuild == 0) return;
  counts[s] = verlet_count_candidates(s, v, grid, half_skin);
}

__global__ void fill_kernel(GrainView v, CellGrid grid, Real half_skin, VerletListView list, uint64_t capacity,
                            Real* x0, Real* y0, Real* z0, VerletFlags* f, const DeviceScalars* sc) {
  const uint32_t s = blockIdx.x * blockDim.x + threadIdx.x;
  if (s >= v.n || f->rebuild == 0) return;
  const uint64_t total = list.start[v.n];
  if (total > capacity) {  // no room: nothing stored; the gathers skip and advance() throws
    if (s == 0 && f->overflow == 0) {
      f->overflow = 1;
      f->needed = total;
      f->over_at = static_cast<unsigned long long>(sc->step);
    }
    return;
  }
  verlet_fill_candidates(s, v, grid, half_skin, list.partner + list.start[s]);
  x0[s] = v.x[s];
  y0[s] = v.y[s];
  z0[s] = v.z[s];
}

__global__ void force_rebuild_kernel(VerletFlags* f) { f->rebuild = 1; }

#ifndef TILLSIM_GATHER_MIN_BLOCKS
#define TILLSIM_GATHER_MIN_BLOCKS 6
#endif
__global__ void __launch_bounds__(kBlock, TILLSIM_GATHER_MIN_BLOCKS)
    gather_listed_kernel(GrainView v, VerletListView list, CellGrid grid, SimParams p, DeviceScalars* sc,
                         Real* wall_by_id, const VerletFlags* f) {
  const uint32_t s = blockIdx.x * blockDim.x + threadIdx.x;
  if (s >= v.n || f->overflow != 0) return;
  gather_contacts_listed(s, v, list, grid, p, sc->walls);
  wall_by_id[v.id[s]] = v.wall_fz[s];
  record_contact_overflow(sc, v.id[s], v.n_contacts[s], p.max_contacts);
}

__global__ void chunk_sum_kernel(const Real* by_id, uint32_t n, uint32_t chunks, Real* partial) {
  const uint32_t b = blockIdx.x * blockDim.x + threadIdx.x;
  if (b < chunks) partial[b] = verlet_chunk_sum(by_id, n, b);
}

__global__ void finish_step_kernel(const Real* partial, uint32_t chunks, DeviceScalars* sc, bool write_force,
                                   VerletFlags* f) {
  if (write_force) sc->top.force = verlet_sum_of_chunks(partial, chunks);
  if (f->rebuild != 0) {
    f->rebuild = 0;
    f->builds += 1;
  }
}

}  // namespace

size_t VerletStage::bytes_for(uint32_t n, uint64_t room) {
  if (room == 0) room = uint64_t(kVerletRoomPerGrain) * n;
  return (2 * (size_t(n) + 1) + room) * sizeof(uint32_t) + 4 * size_t(n) * sizeof(Real) +
         size_t(verlet_sum_chunks(n)) * sizeof(Real) + sizeof(VerletFlags);
}

size_t VerletStage::bytes() const {
  size_t b = counts_.bytes() + start_.bytes() + partner_.bytes() + wall_by_id_.bytes() + partial_.bytes() +
             flags_.bytes();
  for (const auto& a : x0_) b += a.bytes();
  return b;
}

void VerletStage::resize(uint32_t n, cudaStream_t stream) {
  n_ = n;
  counts_.allocate(size_t(n) + 1);
  start_.allocate(size_t(n) + 1);
  for (auto& a : x0_) a.allocate(n);
  wall_by_id_.allocate(n);
  partial_.allocate(verlet_sum_chunks(n));
  flags_.allocate(1);
  partner_.release();
  TILLSIM_CUDA_CHECK(cudaMemsetAsync(counts_.data(), 0, counts_.bytes(), stream));
  TILLSIM_CUDA_CHECK(cudaMemsetAsync(start_.data(), 0, start_.bytes(), stream));
  TILLSIM_CUDA_CHECK(cudaMemsetAsync(wall_by_id_.data(), 0, wall_by_id_.bytes(), stream));
  VerletFlags f{};
  f.rebuild = 1;
  TILLSIM_CUDA_CHECK(cudaMemcpyAsync(flags_.data(), &f, sizeof f, cudaMemcpyHostToDevice, stream));
  // (f lives on the stack: wait for the copy)
  TILLSIM_CUDA_CHECK(cudaStreamSynchronize(stream));
}

void VerletStage::reserve(size_t capacity) { partner_.allocate(std::max<size_t>(capacity, 1)); }

VerletListView VerletStage::view() const {
  return {start_.data(), partner_.data(), x0_[0].data(), x0_[1].data(), x0_[2].data()};
}

void VerletStage::force_rebuild(cudaStream_t stream) {
  force_rebuild_kernel<<<1, 1, 0, stream>>>(flags_.data());
  TILLSIM_CUDA_CHECK_LAUNCH("force_rebuild_kernel");
}

void VerletStage::count(const GrainView& v, const CellGrid& grid, Real half_skin, cudaStream_t stream) {
  if (n_ == 0) return;
  count_kernel<<<blocks_for(n_), kBlock, 0, stream>>>(v, grid, half_skin, counts_.data(), flags_.data());
  TILLSIM_CUDA_CHECK_LAUNCH("count_kernel");
  launch_block_exclusive_scan(counts_.data(), start_.data(), n_ + 1, rebuild_flag(), stream);
}

void VerletStage::fill(const GrainView& v, const CellGrid& grid, Real half_skin, const DeviceScalars* sc,
                       cudaStream_t stream) {
  if (n_ == 0) return;
  fill_kernel<<<blocks_for(n_), kBlock, 0, stream>>>(v, grid, half_skin, view(), partner_.size(), x0_[0].data(),
                                                     x0_[1].data(), x0_[2].data(), flags_.data(), sc);
  TILLSIM_CUDA_CHECK_LAUNCH("fill_kernel");
}

uint64_t VerletStage::read_total(cudaStream_t stream) {
  uint32_t total = 0;
  TILLSIM_CUDA_CHECK(cudaMemcpyAsync(&total, start_.data() + n_, sizeof total, cudaMemcpyDeviceToHost, stream));
  TILLSIM_CUDA_CHECK(cudaStreamSynchronize(stream));
  return total;
}

void VerletStage::gather(const GrainView& v, const CellGrid& grid, const SimParams& p, DeviceScalars* sc,
                         cudaStream_t stream) {
  if (n_ == 0) return;
  gather_listed_kernel<<<blocks_for(n_), kBlock, 0, stream>>>(v, view(), grid, p, sc, wall_by_id_.data(),
                                                              flags_.data());
  TILLSIM_CUDA_CHECK_LAUNCH("gather_listed_kernel");
}

void VerletStage::finish_step(DeviceScalars* sc, bool write_force, cudaStream_t stream) {
  const uint32_t chunks = verlet_sum_chunks(n_);
  if (write_force && chunks > 0) {
    chunk_sum_kernel<<<blocks_for(chunks), kBlock, 0, stream>>>(wall_by_id_.data(), n_, chunks, partial_.data());
    TILLSIM_CUDA_CHECK_LAUNCH("chunk_sum_kernel");
  }
  finish_step_kernel<<<1, 1, 0, stream>>>(partial_.data(), chunks, sc, write_force, flags_.data());
  TILLSIM_CUDA_CHECK_LAUNCH("finish_step_kernel");
}

VerletFlags VerletStage::read_flags(cudaStream_t stream) {
  VerletFlags f{};
  TILLSIM_CUDA_CHECK(cudaMemcpyAsync(&f, flags_.data(), sizeof f, cudaMemcpyDeviceToHost, stream));
  TILLSIM_CUDA_CHECK(cudaStreamSynchronize(stream));
  return f;
}

}  // namespace tillsim::gpu
