#include <cub/device/device_reduce.cuh>

#include "reduce.cuh"

namespace tillsim::gpu {

size_t Reducer::bytes_for(uint32_t n) {
  size_t a = 0, b = 0;
  TILLSIM_CUDA_CHECK(
      cub::DeviceReduce::Sum(nullptr, a, static_cast<const Real*>(nullptr), static_cast<Real*>(nullptr), int(n)));
  TILLSIM_CUDA_CHECK(cub::DeviceReduce::Max(nullptr, b, static_cast<const uint32_t*>(nullptr),
                                            static_cast<uint32_t*>(nullptr), int(n)));
  return a > b ? a : b;
}

void Reducer::resize(uint32_t n) {
  n_ = n;
  temp_.allocate(bytes_for(n) + 16);
}

void Reducer::sum(const Real* in, Real* out, cudaStream_t stream) {
  if (n_ == 0) {
    TILLSIM_CUDA_CHECK(cudaMemsetAsync(out, 0, sizeof(Real), stream));
    return;
  }
  size_t bytes = temp_.bytes();
  TILLSIM_CUDA_CHECK(cub::DeviceReduce::Sum(temp_.data(), bytes, in, out, int(n_), stream));
}

void Reducer::max(const uint32_t* in, uint32_t* out, cudaStream_t stream) {
  if (n_ == 0) {
    TILLSIM_CUDA_CHECK(cudaMemsetAsync(out, 0, sizeof(uint32_t), stream));
    return;
  }
  size_t bytes = temp_.bytes();
  TILLSIM_CUDA_CHECK(cub::DeviceReduce::Max(temp_.data(), bytes, in, out, int(n_), stream));
}

}  // namespace tillsim::gpu
