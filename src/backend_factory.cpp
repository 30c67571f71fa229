// Backend selection: the CPU backend (decomposed over the ranks of an MPI launch), or the CUDA
// backend when compiled in and usable.
#include "cpu_backend.h"
#include "mpi/decomposed.h"
#include "tillsim/backend.h"
#include "tillsim/error.h"
#if defined(TILLSIM_HAVE_CUDA)
#include "cuda_backend.h"
#endif

namespace tillsim {

std::unique_ptr<Backend> make_backend(const std::string& kind, const BackendOptions& options) {
  check_backend_options(kind, options);
  if (options.mpi_ranks > 1 && (kind == "cpu" || kind == "auto")) return make_decomposed_backend(options);
  if (kind == "cpu") return std::make_unique<CpuBackend>(options);
  if (kind == "cuda" || kind == "auto") {
#if defined(TILLSIM_HAVE_CUDA)
    std::string why;
    if (cuda_backend_usable(options.device, &why)) return make_cuda_backend(options);
    if (kind == "cuda") throw RunError("CUDA backend unavailable: " + why);
    return std::make_unique<CpuBackend>(options);
#else
    if (kind == "cuda")
      throw RunError("this tillsim was built without CUDA: rebuild with -DTILLSIM_CUDA=ON on a machine with nvcc");
    return std::make_unique<CpuBackend>(options);
#endif
  }
  throw InputError("unknown backend '" + kind + "': use cpu, cuda or auto");
}

}  // namespace tillsim
