// Device reductions through CUB: deterministic for a fixed size (no atomics), results stay on the
// device unless asked for.
#pragma once
#include <cuda_runtime.h>

#include "device_buffer.cuh"
#include "tillsim/real.h"

namespace tillsim::gpu {

class Reducer {
 public:
  void resize(uint32_t n);
  static size_t bytes_for(uint32_t n);
  size_t bytes() const { return temp_.bytes(); }
  // *out = sum of in[0..n) (tree order fixed by n), on the device.
  void sum(const Real* in, Real* out, cudaStream_t stream);
  // *out = max of in[0..n), on the device.
  void max(const uint32_t* in, uint32_t* out, cudaStream_t stream);

 private:
  uint32_t n_ = 0;
  DeviceBuffer<unsigned char> temp_;
};

}  // namespace tillsim::gpu
