#include "mpi/launch.h"

#include <cerrno>
#include <climits>
#include <cstdlib>
#include <initializer_list>
#include <string>

namespace tillsim {

namespace {

// The value of the first of `names` that is set and a whole number >= `least`; `fallback` if none.
int number_of(const std::function<const char*(const char*)>& get, std::initializer_list<const char*> names, int least,
              int fallback) {
  for (const char* name : names) {
    const char* v = get(name);
    if (v == nullptr || *v == '\0') continue;
    char* end = nullptr;
    errno = 0;
    const long n = std::strtol(v, &end, 10);
    if (*end == '\0' && errno == 0 && n >= least && n <= INT_MAX) return int(n);
  }
  return fallback;
}

}  // namespace

Launch launch_from(const std::function<const char*(const char*)>& get) {
  Launch l;
  for (const char* v : {"OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_RANK", "PMI_SIZE"})
    if (get(v) != nullptr) l.by_launcher = true;
  if (!l.by_launcher) {
    // srun sets the step's variables on every task whatever its MPI plugin (a batch script's own
    // environment has SLURM_NTASKS but no step): a step without PMI or PMIx started copies.
    l.srun_tasks = number_of(get, {"SLURM_STEP_NUM_TASKS"}, 1, 0);
    if (l.srun_tasks > 0) l.rank = number_of(get, {"SLURM_PROCID"}, 0, 0);
    return l;
  }
  l.rank = number_of(get, {"OMPI_COMM_WORLD_RANK", "PMI_RANK", "PMIX_RANK"}, 0, 0);
  l.size = number_of(get, {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE"}, 1, 0);
  if (l.size == 0)  // PMIx alone does not say; srun does
    l.size = get("PMIX_RANK") != nullptr ? number_of(get, {"SLURM_STEP_NUM_TASKS"}, 1, 1) : 1;
  return l;
}

Launch launch_from_environment() {
  return launch_from([](const char* name) { return std::getenv(name); });
}

std::string refusal_without_mpi(const Launch& l) {
  if (l.size <= 1) return {};
  return "this tillsim was built without MPI, and an MPI launcher started it as " + std::to_string(l.size) +
         " processes, each of which would run the whole command and write the same outputs; rebuild with "
         "-DTILLSIM_MPI=ON (Debian: libopenmpi-dev) or run one process";
}

std::string refusal_without_pmi(const Launch& l, bool built_with_mpi) {
  if (l.by_launcher || l.srun_tasks <= 1) return {};
  const std::string fix = built_with_mpi ? "launch it with srun --mpi=pmix (srun --mpi=list shows the plugins; the one "
                                           "of the MPI this tillsim was built with)"
                                         : "this tillsim was built without MPI: rebuild with -DTILLSIM_MPI=ON "
                                           "(Debian: libopenmpi-dev) and launch it with srun --mpi=pmix";
  return "srun started this tillsim as one of " + std::to_string(l.srun_tasks) +
         " tasks with no PMI or PMIx variables (srun --mpi=none, or this cluster's default MPI plugin), so each would "
         "run the whole command alone as one rank and write the same outputs: " +
         fix + ", or run one task (srun --ntasks 1)";
}

}  // namespace tillsim
