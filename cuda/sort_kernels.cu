#include <cub/device/device_radix_sort.cuh>
#include <cub/device/device_scan.cuh>

#include <cstdlib>
#include <string>

#include "sort_kernels.cuh"

namespace tillsim::gpu {
namespace {

constexpr int kBlock = 256;

int32_t bits_for(uint64_t max_value) {
  int32_t b = 1;
  while (b < 64 && (max_value >> b) != 0) ++b;
  return b;
}

__global__ void reorder_kernel(GrainView src, GrainView dst, const uint32_t* order, const unsigned long long* keys,
                               int32_t id_bits, uint32_t* cell_start, uint32_t* cell_end) {
  const uint32_t s = blockIdx.x * blockDim.x + threadIdx.x;
  const uint32_t n = src.n;
  if (s >= n) return;
  const uint32_t o = order[s];
  // Every Moved field of the table, in table order: straight-line loads and stores (the sort
  // resolves at compile time). The history column h_row follows its grain.
#define TILLSIM_GRAIN_REORDER(m, v, T, unit, sec, comp, file, sort, ...) \
  if constexpr (GrainSort::sort == GrainSort::Moved) dst.v[s] = src.v[o];
  TILLSIM_GRAIN_FIELDS(TILLSIM_GRAIN_REORDER)
#undef TILLSIM_GRAIN_REORDER
  if (!keys) return;  // counting sort: the bounds are its scan
  // Cell bounds: slot s starts its cell when the previous slot is in another cell.
  const uint32_t c = uint32_t(keys[s] >> id_bits);
  if (s == 0 || uint32_t(keys[s - 1] >> id_bits) != c) cell_start[c] = s;
  if (s == n - 1 || uint32_t(keys[s + 1] >> id_bits) != c) cell_end[c] = s + 1;
}

__global__ void count_cells_kernel(const unsigned long long* keys, uint32_t n, int32_t id_bits, uint32_t* count) {
  const uint32_t s = blockIdx.x * blockDim.x + threadIdx.x;
  if (s >= n) return;
  atomicAdd(&count[uint32_t(keys[s] >> id_bits)], 1u);
}

// Place each grain in its cell's range (in arbitrary order within the cell) as (id << 32 | slot).
__global__ void scatter_kernel(const unsigned long long* keys, uint32_t n, int32_t id_bits, const uint32_t* start,
                               uint32_t* fill, unsigned long long* items) {
  const uint32_t s = blockIdx.x * blockDim.x + threadIdx.x;
  if (s >= n) return;
  const unsigned long long k = keys[s];
  const uint32_t c = uint32_t(k >> id_bits);
  const uint32_t id = uint32_t(k & ((1ull << id_bits) - 1));
  const uint32_t pos = start[c] + atomicAdd(&fill[c], 1u);
  items[pos] = (static_cast<unsigned long long>(id) << 32) | s;
}

// One thread per cell: insertion sort of its (few) grains by id, then the slot order.
__global__ void sort_cells_kernel(const uint32_t* start, uint32_t n_cells, unsigned long long* items,
                                  uint32_t* order) {
  const uint32_t c = blockIdx.x * blockDim.x + threadIdx.x;
  if (c >= n_cells) return;
  const uint32_t b = start[c], e = start[c + 1];
  for (uint32_t i = b + 1; i < e; ++i) {
    const unsigned long long x = items[i];
    uint32_t j = i;
    for (; j > b && items[j - 1] > x; --j) items[j] = items[j - 1];
    items[j] = x;
  }
  for (uint32_t i = b; i < e; ++i) order[i] = uint32_t(items[i] & 0xFFFFFFFFu);
}

size_t sort_temp_bytes(uint32_t n, uint32_t n_cells, int32_t key_bits) {
  size_t radix = 0, scan = 0;
  cub::DoubleBuffer<unsigned long long> k(nullptr, nullptr);
  cub::DoubleBuffer<uint32_t> v(nullptr, nullptr);
  TILLSIM_CUDA_CHECK(cub::DeviceRadixSort::SortPairs(nullptr, radix, k, v, n, 0, key_bits));
  TILLSIM_CUDA_CHECK(cub::DeviceScan::ExclusiveSum(nullptr, scan, static_cast<const uint32_t*>(nullptr),
                                                   static_cast<uint32_t*>(nullptr), int(n_cells + 1)));
  return radix > scan ? radix : scan;
}

bool counting_sort_chosen() {
  const char* m = std::getenv("TILLSIM_CUDA_SORT");
  return !(m && std::string(m) == "radix");
}

}  // namespace

size_t CellSorter::bytes_for(uint32_t n, uint32_t n_cells) {
  const int32_t key_bits = bits_for(n_cells ? n_cells - 1 : 0) + bits_for(n ? n - 1 : 0);
  return size_t(n) * 2 * (sizeof(unsigned long long) + sizeof(uint32_t)) +
         size_t(n_cells + 1) * 2 * sizeof(uint32_t) + sort_temp_bytes(n, n_cells, key_bits);
}

size_t CellSorter::bytes() const {
  return keys_[0].bytes() + keys_[1].bytes() + slots_[0].bytes() + slots_[1].bytes() + cells_.bytes() +
         temp_.bytes();
}

void CellSorter::resize(uint32_t n, uint32_t n_cells) {
  n_ = n;
  n_cells_ = n_cells;
  id_bits_ = bits_for(n ? n - 1 : 0);
  key_bits_ = id_bits_ + bits_for(n_cells ? n_cells - 1 : 0);
  for (int b = 0; b < 2; ++b) {
    keys_[b].allocate(n);
    slots_[b].allocate(n);
  }
  cells_.allocate(size_t(2) * (n_cells + 1));
  temp_.allocate(sort_temp_bytes(n, n_cells, key_bits_));
  counting_ = counting_sort_chosen();
}

void CellSorter::sort(cudaStream_t stream) {
  if (n_ == 0) return;
  if (counting_) {
    uint32_t* start = cells_.data();
    uint32_t* count = cells_.data() + n_cells_ + 1;
    const size_t count_bytes = size_t(n_cells_ + 1) * sizeof(uint32_t);
    const unsigned grain_blocks = (n_ + kBlock - 1) / kBlock, cell_blocks = (n_cells_ + kBlock - 1) / kBlock;
    TILLSIM_CUDA_CHECK(cudaMemsetAsync(count, 0, count_bytes, stream));
    count_cells_kernel<<<grain_blocks, kBlock, 0, stream>>>(keys_[0].data(), n_, id_bits_, count);
    TILLSIM_CUDA_CHECK_LAUNCH("count_cells_kernel");
    size_t temp_bytes = temp_.bytes();
    TILLSIM_CUDA_CHECK(cub::DeviceScan::ExclusiveSum(temp_.data(), temp_bytes, count, start, int(n_cells_ + 1), stream));
    TILLSIM_CUDA_CHECK(cudaMemsetAsync(count, 0, count_bytes, stream));
    scatter_kernel<<<grain_blocks, kBlock, 0, stream>>>(keys_[0].data(), n_, id_bits_, start, count, keys_[1].data());
    TILLSIM_CUDA_CHECK_LAUNCH("scatter_kernel");
    sort_cells_kernel<<<cell_blocks, kBlock, 0, stream>>>(start, n_cells_, keys_[1].data(), slots_[1].data());
    TILLSIM_CUDA_CHECK_LAUNCH("sort_cells_kernel");
    sorted_keys_ = nullptr;
    order_ = slots_[1].data();
    return;
  }
  cub::DoubleBuffer<unsigned long long> k(keys_[0].data(), keys_[1].data());
  cub::DoubleBuffer<uint32_t> v(slots_[0].data(), slots_[1].data());
  size_t temp_bytes = temp_.bytes();
  TILLSIM_CUDA_CHECK(cub::DeviceRadixSort::SortPairs(temp_.data(), temp_bytes, k, v, n_, 0, key_bits_, stream));
  // Which buffer holds the result depends only on the number of passes (fixed by key_bits_).
  sorted_keys_ = k.Current();
  order_ = v.Current();
}

void CellSorter::reorder(const GrainView& src, const GrainView& dst, cudaStream_t stream) {
  if (n_ == 0) return;
  if (!counting_) TILLSIM_CUDA_CHECK(cudaMemsetAsync(cells_.data(), 0, cells_.bytes(), stream));
  reorder_kernel<<<(n_ + kBlock - 1) / kBlock, kBlock, 0, stream>>>(src, dst, order_,
                                                                     sorted_keys_, id_bits_, cells_.data(),
                                                                     cells_.data() + n_cells_ + 1);
  TILLSIM_CUDA_CHECK_LAUNCH("reorder_kernel");
}

}  // namespace tillsim::gpu
