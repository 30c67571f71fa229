// Memory limits: what a run needs is computed before anything is allocated, and a run that does
// not fit is refused with the largest grain count that would.
#pragma once
#include <cstdint>
#include <string>

#include "tillsim/state.h"

namespace tillsim {

// Bytes the CPU backend allocates for n grains with max_contacts history slots each (one history
// table, sort scratch), the contact cell grid and a fluid grid of fluid_cells cells.
uint64_t cpu_backend_bytes(uint64_t n_grains, int32_t max_contacts, uint64_t contact_cells, uint64_t fluid_cells);

// Memory this process may still allocate, bytes: `limit` (BackendOptions::memory_limit_bytes, for
// tests and batch systems) when non-zero, else MemAvailable of /proc/meminfo; 0 when unknown (no
// check then).
uint64_t available_host_memory(uint64_t limit);

// Throws RunError when the CPU backend for `s` needs more than `available` bytes (0: unknown):
// "the CPU backend needs 12.3 GiB for 50000000 grains (max_contacts 24), 8.0 GiB are available:
// at most 32000000 grains fit; ...".
void check_cpu_memory(const State& s, uint64_t available);

}  // namespace tillsim
