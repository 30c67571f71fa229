#include "cuda_check.cuh"
#include "watchdog.cuh"

namespace tillsim::gpu {
namespace {

__device__ unsigned long long real_bits(Real r) {
#if defined(TILLSIM_SINGLE_PRECISION)
  return (unsigned long long)__float_as_uint(r);
#else
  return (unsigned long long)__double_as_longlong(r);
#endif
}

__global__ void watchdog_kernel(GrainView v, SimParams p, CellGrid grid, WatchdogLimits lim, WatchdogWords* out) {
  const uint32_t s = blockIdx.x * blockDim.x + threadIdx.x;
  if (s >= v.n) return;
  const uint32_t code = watchdog_grain(s, v, p, lim);
  if (code != kWatchOk) {
    atomicMin(&out->first, ((unsigned long long)code << 32) | v.id[s]);
    return;
  }
  uint32_t partner;
  const WallSet walls = make_walls(p);
  const Real worst = watchdog_overlap(s, v, grid, walls, &partner);
  if (worst > Real(0)) atomicMax(&out->overlap, real_bits(worst));  // non-negative: bits order as values
}

}  // namespace

WatchdogWords run_watchdog_scan(const GrainView& v, const SimParams& p, const CellGrid& grid, const WatchdogLimits& lim,
                                WatchdogWords* out, cudaStream_t stream) {
  const WatchdogWords init;
  TILLSIM_CUDA_CHECK(cudaMemcpyAsync(out, &init, sizeof init, cudaMemcpyHostToDevice, stream));
  if (v.n > 0) {
    const int block = 256;
    watchdog_kernel<<<(v.n + block - 1) / block, block, 0, stream>>>(v, p, grid, lim, out);
    TILLSIM_CUDA_CHECK(cudaGetLastError());
  }
  WatchdogWords h;
  TILLSIM_CUDA_CHECK(cudaMemcpyAsync(&h, out, sizeof h, cudaMemcpyDeviceToHost, stream));
  TILLSIM_CUDA_CHECK(cudaStreamSynchronize(stream));
  return h;
}

}  // namespace tillsim::gpu
