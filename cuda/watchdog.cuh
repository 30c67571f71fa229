// The watchdog's device scan: one pass over the grains calling the TILLSIM_HD checks of
// tillsim/physics/watchdog.h, reduced on the device to two words (order-free min/max atomics, so
// the answer is deterministic); only they travel to the host.
#pragma once
#include <cuda_runtime.h>

#include "tillsim/physics/watchdog.h"

namespace tillsim::gpu {

struct WatchdogWords {
  unsigned long long first = ~0ull;  // min over grains of (code << 32 | id), ~0: none
  unsigned long long overlap = 0;    // max overlap ratio (bits of a non-negative Real as u64)
};

// out: a device WatchdogWords (reset here). Grains, cell bounds and walls of the current state.
// Returns the words on the host (synchronises `stream`).
WatchdogWords run_watchdog_scan(const GrainView& v, const SimParams& p, const CellGrid& grid, const WatchdogLimits& lim,
                                WatchdogWords* out, cudaStream_t stream);

}  // namespace tillsim::gpu
