// Entry points of the CUDA backend, callable from host code compiled without nvcc.
#pragma once
#include <memory>
#include <string>

#include "tillsim/backend.h"

namespace tillsim {

// True when device `device` exists and can run tillsim; otherwise false with the reason in *why.
bool cuda_backend_usable(int device, std::string* why);

// The CUDA backend on device `device`. Throws RunError when it cannot be created.
std::unique_ptr<Backend> make_cuda_backend(int device);

}  // namespace tillsim
