// The BackendOptions flags shared by `tillsim run` and `tillsim bench`.
#pragma once
#include <CLI/CLI.hpp>

#include "tillsim/backend_options.h"

namespace tillsim {

// The flags of add_backend_flags that mean something only beside another choice: whether each was
// given (a flag left at its default and one given with the default value look alike in
// BackendOptions). Pointers into the CLI::App, which owns them.
struct BackendFlags {
  CLI::Option* device = nullptr;  // --device, --gather, --fluid-solve, --no-graphs, --watchdog-scan:
  CLI::Option* gather = nullptr;  // the CUDA backend's choices
  CLI::Option* fluid_solve = nullptr;
  CLI::Option* no_graphs = nullptr;
  CLI::Option* watchdog_scan = nullptr;
  CLI::Option* threads = nullptr;  // the CPU backend's OpenMP threads
  CLI::Option* skin = nullptr;     // the Verlet list's skin
};

// Adds --device, --gather, --fluid-solve, --no-graphs, --watchdog-scan, --memory-limit, --threads,
// --neighbour-list and --skin to `cmd`, writing into `o` (which must outlive the parse); each shows
// its default in --help. A bad name or skin is a CLI usage error naming the flag and the fix.
BackendFlags add_backend_flags(CLI::App& cmd, BackendOptions& o);

// After the parse: throws CLI::ValidationError (one line naming both options and the fix) for a
// flag given where it would be ignored: --skin without --neighbour-list verlet, a CUDA backend
// choice with --backend cpu, --threads with --backend cuda. `backend` is the --backend value
// ("auto" accepts either backend's flags: which one runs is known only at the start).
void check_backend_flags(const BackendFlags& f, const std::string& backend, const BackendOptions& o);

// The one line for `flag` (as given: "--fluid-cell 3") used without `needed`, the option it
// belongs to: "--fluid-cell 3 means something only with --fluid (WHY): add --fluid, or leave
// --fluid-cell out".
std::string orphan_flag_message(const CLI::Option& flag, const std::string& needed, const std::string& why);

}  // namespace tillsim
