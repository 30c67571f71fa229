// Shared by the GPU test suites: skip without a usable device, and the parity round-off bound.
#pragma once
#include <gtest/gtest.h>

#include <string>

#include "tillsim/real.h"
#if defined(TILLSIM_HAVE_CUDA)
#include "cuda_backend.h"
#endif

namespace tillsim::test {

inline bool gpu_usable(std::string* why) {
#if defined(TILLSIM_HAVE_CUDA)
  return cuda_backend_usable(0, why);
#else
  *why = "this build has no CUDA backend";
  return false;
#endif
}

// One step of CPU and GPU from the same state must agree to this relative round-off.
constexpr double kRoundOff = sizeof(Real) == 8 ? 1e-12 : 2e-4;

}  // namespace tillsim::test

#define TILLSIM_REQUIRE_GPU()                                                           \
  do {                                                                                  \
    std::string why_;                                                                   \
    if (!::tillsim::test::gpu_usable(&why_)) GTEST_SKIP() << "no usable GPU: " << why_; \
  } while (0)
