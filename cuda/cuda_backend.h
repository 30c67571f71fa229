// Entry points of the CUDA backend, callable from host code compiled without nvcc.
#pragma once
#include <cstdint>
#include <memory>
#include <string>

#include "tillsim/backend.h"

namespace tillsim {

// True when device `device` exists and can run tillsim; otherwise false with the reason in *why
// ("no CUDA device", compute capability below 7.5, no kernels for the card in this build).
bool cuda_backend_usable(int device, std::string* why);

// The CUDA backend on device options.device with the kernels `options` choose. Throws RunError
// when it cannot be created.
std::unique_ptr<Backend> make_cuda_backend(const BackendOptions& options);

// Bytes of device memory held by `b` when it is a CUDA backend with an uploaded state, else 0.
uint64_t cuda_device_bytes(const Backend& b);

// Bytes of device memory a CUDA backend with `options` allocates for s at upload (grains, history,
// sort, the Verlet list's first estimate, the fluid grid): what an ensemble's members need together.
uint64_t cuda_state_bytes(const State& s, const BackendOptions& options);

// Free bytes on CUDA device `device` now (cudaMemGetInfo).
uint64_t cuda_free_bytes(int device);

// Verlet list builds of `b` since its upload when it is a CUDA backend with the list, else 0.
uint64_t cuda_neighbour_list_builds(Backend& b);

// The contact gather a CUDA backend runs for its uploaded state ("thread", "lanes8", "lanes16",
// "warp", with "(auto)" or "(--gather)" for a forced choice); "" for other backends.
std::string cuda_gather_name(const Backend& b);

// When `b` is a CUDA backend: run `steps` more steps with CUDA events between the stages and
// return a table of the mean time per stage; else "".
std::string cuda_profile_steps(Backend& b, int64_t steps);

}  // namespace tillsim
