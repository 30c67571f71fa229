// RAII device arrays. Allocation failures throw DeviceAllocError with the bytes asked for, so
// the backend can say how many grains would fit.
#pragma once
#include <cuda_runtime.h>

#include <cstddef>
#include <string>

#include "cuda_check.cuh"

namespace tillsim::gpu {

struct DeviceAllocError : RunError {
  DeviceAllocError(size_t bytes_requested, const std::string& what) : RunError(what), bytes(bytes_requested) {}
  size_t bytes;
};

template <class T>
class DeviceBuffer {
 public:
  DeviceBuffer() = default;
  explicit DeviceBuffer(size_t n) { allocate(n); }
  ~DeviceBuffer() { release(); }
  DeviceBuffer(const DeviceBuffer&) = delete;
  DeviceBuffer& operator=(const DeviceBuffer&) = delete;
  DeviceBuffer(DeviceBuffer&& o) noexcept : p_(o.p_), n_(o.n_) {
    o.p_ = nullptr;
    o.n_ = 0;
  }
  DeviceBuffer& operator=(DeviceBuffer&& o) noexcept {
    if (this != &o) {
      release();
      p_ = o.p_;
      n_ = o.n_;
      o.p_ = nullptr;
      o.n_ = 0;
    }
    return *this;
  }

  // Allocate n elements (contents undefined); frees what was held first.
  void allocate(size_t n) {
    release();
    if (n == 0) return;
    void* p = nullptr;
    const cudaError_t e = cudaMalloc(&p, n * sizeof(T));
    if (e != cudaSuccess) {
      (void)cudaGetLastError();  // clear the sticky-free error state
      throw DeviceAllocError(n * sizeof(T), std::string("cudaMalloc of ") + std::to_string(n * sizeof(T)) +
                                                " bytes failed: " + cudaGetErrorString(e));
    }
    p_ = static_cast<T*>(p);
    n_ = n;
  }
  void release() noexcept {
    if (p_) cudaFree(p_);
    p_ = nullptr;
    n_ = 0;
  }
  void swap(DeviceBuffer& o) noexcept {
    T* p = p_;
    p_ = o.p_;
    o.p_ = p;
    const size_t n = n_;
    n_ = o.n_;
    o.n_ = n;
  }

  T* data() const { return p_; }
  size_t size() const { return n_; }
  size_t bytes() const { return n_ * sizeof(T); }

  // Host <-> device copies of the first n elements, ordered on `stream`.
  void copy_from_host(const T* h, size_t n, cudaStream_t stream) {
    if (n) TILLSIM_CUDA_CHECK(cudaMemcpyAsync(p_, h, n * sizeof(T), cudaMemcpyHostToDevice, stream));
  }
  void copy_to_host(T* h, size_t n, cudaStream_t stream) const {
    if (n) TILLSIM_CUDA_CHECK(cudaMemcpyAsync(h, p_, n * sizeof(T), cudaMemcpyDeviceToHost, stream));
  }

 private:
  T* p_ = nullptr;
  size_t n_ = 0;
};

}  // namespace tillsim::gpu
