// An exclusive prefix sum in one block of threads, for the steps that may skip it: the kernel
// reads a device flag first and returns at once when it is 0, so it can sit in every step of a
// CUDA graph and cost only its launch on steps that do not rebuild (the Verlet list's cell sort
// and candidate offsets). Integer sums: exact in any order.
#pragma once
#include <cuda_runtime.h>

#include <cstdint>

namespace tillsim::gpu {

// out[i] = in[0] + ... + in[i - 1] for i < m (out must not alias in), when `when` is null or *when
// is non-zero; otherwise nothing. One block: m up to a few 1e6 (each thread sums a run of m / 1024).
void launch_block_exclusive_scan(const uint32_t* in, uint32_t* out, uint32_t m, const uint32_t* when,
                                 cudaStream_t stream);

// dst[0 .. m) = 0 when `when` is null or *when is non-zero (a memset a flag can skip).
void launch_zero_when(uint32_t* dst, uint32_t m, const uint32_t* when, cudaStream_t stream);

}  // namespace tillsim::gpu
