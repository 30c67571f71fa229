// Every CUDA call and launch is checked: a failure becomes a RunError naming the call, the CUDA
// message, file:line and, where one helps, advice.
#pragma once
#include <cuda_runtime.h>

#include <sstream>
#include <string>

#include "tillsim/error.h"

namespace tillsim::gpu {

inline const char* cuda_error_advice(cudaError_t e) {
  switch (e) {
    case cudaErrorMemoryAllocation:
      return "out of device memory: use fewer grains or a smaller max_contacts";
    case cudaErrorIllegalAddress:
    case cudaErrorLaunchFailure:
      return "the simulation may have diverged: reduce the time step, check initial overlaps";
    case cudaErrorNoKernelImageForDevice:
      return "this build has no kernels for the card: rebuild with CMAKE_CUDA_ARCHITECTURES including it";
    case cudaErrorNoDevice:
      return "no CUDA device is visible (check the driver and CUDA_VISIBLE_DEVICES)";
    case cudaErrorInsufficientDriver:
      return "the NVIDIA driver is older than this CUDA runtime";
    default:
      return nullptr;
  }
}

[[noreturn]] inline void throw_cuda_error(cudaError_t e, const char* call, const char* file, int line) {
  std::ostringstream m;
  m << "CUDA error in " << call << ": " << cudaGetErrorName(e) << " (" << cudaGetErrorString(e) << ") at " << file
    << ":" << line;
  if (const char* advice = cuda_error_advice(e)) m << "; " << advice;
  throw RunError(m.str());
}

}  // namespace tillsim::gpu

#define TILLSIM_CUDA_CHECK(call)                                                                                \
  do {                                                                                                          \
    const cudaError_t tillsim_err_ = (call);                                                                    \
    if (tillsim_err_ != cudaSuccess) ::tillsim::gpu::throw_cuda_error(tillsim_err_, #call, __FILE__, __LINE__); \
  } while (0)

// After a kernel launch: reports a bad launch configuration at once (asynchronous faults surface
// at the next synchronising call, which is checked too).
#define TILLSIM_CUDA_CHECK_LAUNCH(kernel_name)                                                      \
  do {                                                                                              \
    const cudaError_t tillsim_err_ = cudaGetLastError();                                            \
    if (tillsim_err_ != cudaSuccess)                                                                \
      ::tillsim::gpu::throw_cuda_error(tillsim_err_, "launch of " kernel_name, __FILE__, __LINE__); \
  } while (0)
