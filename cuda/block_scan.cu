#include <cub/block/block_scan.cuh>

#include "block_scan.cuh"
#include "cuda_check.cuh"

namespace tillsim::gpu {
namespace {

constexpr int kScanThreads = 1024;
constexpr int kZeroBlock = 256;

__global__ void __launch_bounds__(kScanThreads)
    block_exclusive_scan_kernel(const uint32_t* in, uint32_t* out, uint32_t m, const uint32_t* when) {
  if (when && *when == 0) return;
  using Scan = cub::BlockScan<uint32_t, kScanThreads>;
  __shared__ typename Scan::TempStorage temp;
  // Thread t owns the run [b, e) of consecutive items: its sum, the block's exclusive scan of the
  // sums, then the run written from its offset.
  const uint32_t per = (m + kScanThreads - 1) / kScanThreads;
  const uint32_t b = min(m, threadIdx.x * per), e = min(m, b + per);
  uint32_t local = 0;
  for (uint32_t i = b; i < e; ++i) local += in[i];
  uint32_t before = 0;
  Scan(temp).ExclusiveSum(local, before);
  for (uint32_t i = b; i < e; ++i) {
    const uint32_t x = in[i];
    out[i] = before;
    before += x;
  }
}

__global__ void zero_when_kernel(uint32_t* dst, uint32_t m, const uint32_t* when) {
  if (when && *when == 0) return;
  const uint32_t i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i < m) dst[i] = 0;
}

}  // namespace

void launch_block_exclusive_scan(const uint32_t* in, uint32_t* out, uint32_t m, const uint32_t* when,
                                 cudaStream_t stream) {
  if (m == 0) return;
  block_exclusive_scan_kernel<<<1, kScanThreads, 0, stream>>>(in, out, m, when);
  TILLSIM_CUDA_CHECK_LAUNCH("block_exclusive_scan_kernel");
}

void launch_zero_when(uint32_t* dst, uint32_t m, const uint32_t* when, cudaStream_t stream) {
  if (m == 0) return;
  zero_when_kernel<<<(m + kZeroBlock - 1) / kZeroBlock, kZeroBlock, 0, stream>>>(dst, m, when);
  TILLSIM_CUDA_CHECK_LAUNCH("zero_when_kernel");
}

}  // namespace tillsim::gpu
