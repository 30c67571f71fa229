// Stub of the CUDA backend (foundation issue): the interface exists, the kernels follow.
#include "cuda_backend.h"
#include "tillsim/error.h"

namespace tillsim {

bool cuda_backend_usable(int, std::string* why) {
  if (why) *why = "the CUDA backend is not implemented in this build yet";
  return false;
}

std::unique_ptr<Backend> make_cuda_backend(int) {
  throw RunError("the CUDA backend is not implemented in this build yet");
}

}  // namespace tillsim
