#include <cub/device/device_scan.cuh>

#include "block_scan.cuh"
#include "sort_kernels.cuh"

namespace tillsim::gpu {
namespace {

constexpr int kBlock = 256;

int32_t bits_for(uint64_t max_value) {
  int32_t b = 1;
  while (b < 64 && (max_value >> b) != 0) ++b;
  return b;
}

// Every kernel of the sort takes `when`: null (always run) or a device flag that skips it when 0.
inline __device__ bool skipped(const uint32_t* when) { return when && *when == 0; }

__global__ void reorder_kernel(GrainView src, GrainView dst, const uint32_t* order, const uint32_t* when) {
  const uint32_t s = blockIdx.x * blockDim.x + threadIdx.x;
  const uint32_t n = src.n;
  if (s >= n || skipped(when)) return;
  const uint32_t o = order[s];
  // Every Moved field of the table, in table order: straight-line loads and stores (the sort
  // resolves at compile time). The history column h_col follows its grain.
#define TILLSIM_GRAIN_REORDER(m, v, T, unit, sec, comp, file, sort, ...) \
  if constexpr (GrainSort::sort == GrainSort::Moved) dst.v[s] = src.v[o];
  TILLSIM_GRAIN_FIELDS(TILLSIM_GRAIN_REORDER)
#undef TILLSIM_GRAIN_REORDER
}

// Slot s of every Moved field from src to dst, in the same slot.
__global__ void copy_moved_kernel(GrainView src, GrainView dst, const uint32_t* when) {
  const uint32_t s = blockIdx.x * blockDim.x + threadIdx.x;
  if (s >= src.n || skipped(when)) return;
#define TILLSIM_GRAIN_COPY(m, v, T, unit, sec, comp, file, sort, ...) \
  if constexpr (GrainSort::sort == GrainSort::Moved) dst.v[s] = src.v[s];
  TILLSIM_GRAIN_FIELDS(TILLSIM_GRAIN_COPY)
#undef TILLSIM_GRAIN_COPY
}

__global__ void count_cells_kernel(const unsigned long long* keys, uint32_t n, int32_t id_bits, uint32_t* count,
                                   const uint32_t* when) {
  const uint32_t s = blockIdx.x * blockDim.x + threadIdx.x;
  if (s >= n || skipped(when)) return;
  atomicAdd(&count[uint32_t(keys[s] >> id_bits)], 1u);
}

// Place each grain in its cell's range (in arbitrary order within the cell) as (id << 32 | slot).
__global__ void scatter_kernel(const unsigned long long* keys, uint32_t n, int32_t id_bits, const uint32_t* start,
                               uint32_t* fill, unsigned long long* items, const uint32_t* when) {
  const uint32_t s = blockIdx.x * blockDim.x + threadIdx.x;
  if (s >= n || skipped(when)) return;
  const unsigned long long k = keys[s];
  const uint32_t c = uint32_t(k >> id_bits);
  const uint32_t id = uint32_t(k & ((1ull << id_bits) - 1));
  const uint32_t pos = start[c] + atomicAdd(&fill[c], 1u);
  items[pos] = (static_cast<unsigned long long>(id) << 32) | s;
}

// One thread per cell: insertion sort of its (few) grains by id, then the slot order.
__global__ void sort_cells_kernel(const uint32_t* start, uint32_t n_cells, unsigned long long* items, uint32_t* order,
                                  const uint32_t* when) {
  const uint32_t c = blockIdx.x * blockDim.x + threadIdx.x;
  if (c >= n_cells || skipped(when)) return;
  const uint32_t b = start[c], e = start[c + 1];
  for (uint32_t i = b + 1; i < e; ++i) {
    const unsigned long long x = items[i];
    uint32_t j = i;
    for (; j > b && items[j - 1] > x; --j) items[j] = items[j - 1];
    items[j] = x;
  }
  for (uint32_t i = b; i < e; ++i) order[i] = uint32_t(items[i] & 0xFFFFFFFFu);
}

// Temporary storage of the scan of n_cells + 1 counts.
size_t sort_temp_bytes(uint32_t n_cells) {
  size_t scan = 0;
  TILLSIM_CUDA_CHECK(cub::DeviceScan::ExclusiveSum(nullptr, scan, static_cast<const uint32_t*>(nullptr),
                                                   static_cast<uint32_t*>(nullptr), int(n_cells + 1)));
  return scan;
}

}  // namespace

size_t CellSorter::bytes_for(uint32_t n, uint32_t n_cells) {
  return size_t(n) * 2 * (sizeof(unsigned long long) + sizeof(uint32_t)) + size_t(n_cells + 1) * 2 * sizeof(uint32_t) +
         sort_temp_bytes(n_cells);
}

size_t CellSorter::bytes() const {
  return keys_[0].bytes() + keys_[1].bytes() + slots_[0].bytes() + slots_[1].bytes() + cells_.bytes() + temp_.bytes();
}

void CellSorter::resize(uint32_t n, uint32_t n_cells) {
  n_ = n;
  n_cells_ = n_cells;
  id_bits_ = bits_for(n ? n - 1 : 0);
  for (int b = 0; b < 2; ++b) {
    keys_[b].allocate(n);
    slots_[b].allocate(n);
  }
  cells_.allocate(size_t(2) * (n_cells + 1));
  temp_.allocate(sort_temp_bytes(n_cells));
}

void CellSorter::sort(cudaStream_t stream, const uint32_t* when) {
  if (n_ == 0) return;
  uint32_t* start = cells_.data();
  uint32_t* count = cells_.data() + n_cells_ + 1;
  const size_t count_bytes = size_t(n_cells_ + 1) * sizeof(uint32_t);
  const unsigned grain_blocks = (n_ + kBlock - 1) / kBlock, cell_blocks = (n_cells_ + kBlock - 1) / kBlock;
  // Unconditional: memsets and CUB's scan (the cell walk's path); with a flag, kernels it can skip.
  auto zero_counts = [&] {
    if (when)
      launch_zero_when(count, n_cells_ + 1, when, stream);
    else
      TILLSIM_CUDA_CHECK(cudaMemsetAsync(count, 0, count_bytes, stream));
  };
  zero_counts();
  count_cells_kernel<<<grain_blocks, kBlock, 0, stream>>>(keys_[0].data(), n_, id_bits_, count, when);
  TILLSIM_CUDA_CHECK_LAUNCH("count_cells_kernel");
  if (when) {
    launch_block_exclusive_scan(count, start, n_cells_ + 1, when, stream);
  } else {
    size_t temp_bytes = temp_.bytes();
    TILLSIM_CUDA_CHECK(
        cub::DeviceScan::ExclusiveSum(temp_.data(), temp_bytes, count, start, int(n_cells_ + 1), stream));
  }
  zero_counts();
  scatter_kernel<<<grain_blocks, kBlock, 0, stream>>>(keys_[0].data(), n_, id_bits_, start, count, keys_[1].data(),
                                                      when);
  TILLSIM_CUDA_CHECK_LAUNCH("scatter_kernel");
  sort_cells_kernel<<<cell_blocks, kBlock, 0, stream>>>(start, n_cells_, keys_[1].data(), slots_[1].data(), when);
  TILLSIM_CUDA_CHECK_LAUNCH("sort_cells_kernel");
}

void CellSorter::reorder(const GrainView& src, const GrainView& dst, cudaStream_t stream, const uint32_t* when) {
  if (n_ == 0) return;
  // slots_[1]: the order the per-cell sort wrote; the cell bounds are the scan's.
  reorder_kernel<<<(n_ + kBlock - 1) / kBlock, kBlock, 0, stream>>>(src, dst, slots_[1].data(), when);
  TILLSIM_CUDA_CHECK_LAUNCH("reorder_kernel");
}

void CellSorter::copy_moved(const GrainView& src, const GrainView& dst, cudaStream_t stream, const uint32_t* when) {
  if (n_ == 0) return;
  copy_moved_kernel<<<(n_ + kBlock - 1) / kBlock, kBlock, 0, stream>>>(src, dst, when);
  TILLSIM_CUDA_CHECK_LAUNCH("copy_moved_kernel");
}

}  // namespace tillsim::gpu
