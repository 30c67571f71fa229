// The BackendOptions flags shared by `tillsim run` and `tillsim bench`.
#pragma once
#include <CLI/CLI.hpp>

#include "tillsim/backend_options.h"

namespace tillsim {

// Adds --device, --gather, --fluid-solve, --no-graphs, --watchdog-scan and --memory-limit to
// `cmd`, writing into `o` (which must outlive the parse); each shows its default in --help. A bad
// name is a CLI usage error naming the flag and the accepted values.
void add_backend_flags(CLI::App& cmd, BackendOptions& o);

}  // namespace tillsim
