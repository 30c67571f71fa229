// The BackendOptions flags shared by `tillsim run` and `tillsim bench`.
#pragma once
#include <CLI/CLI.hpp>

#include "tillsim/backend_options.h"

namespace tillsim {

// Adds --device, --gather, --fluid-solve, --no-graphs, --watchdog-scan, --memory-limit, --threads,
// --neighbour-list and --skin to `cmd`, writing into `o` (which must outlive the parse); each shows
// its default in --help. A bad name or skin is a CLI usage error naming the flag and the fix.
void add_backend_flags(CLI::App& cmd, BackendOptions& o);

}  // namespace tillsim
