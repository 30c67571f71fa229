// The run watchdog: a cheap scan of the backend's state every chunk of steps (driver), so that a
// diverging run stops with a message naming the step, the grain and the likely cause instead of
// writing snapshots full of NaN. The per-grain checks are in tillsim/physics/watchdog.h.
#pragma once
#include <string>

#include "tillsim/physics/watchdog.h"
#include "tillsim/state.h"

namespace tillsim {

struct WatchdogReport {
  uint32_t code = kWatchOk;       // WatchdogCode
  int64_t step = 0;               // step of the scan
  double t = 0;                   // s
  uint32_t grain = kNoPartner;    // grain id (kNoPartner for a wall problem)
  uint32_t partner = kNoPartner;  // overlap partner: grain id or kWallPartnerBase + wall index
  Real value = 0;                 // |v| dt / r, overlap / min r, or the wall's z
  Real limit = 0;                 // the bound it broke
  Vec3 x{0, 0, 0}, v{0, 0, 0};    // position and velocity of the grain, m, m/s
  Real radius = 0;
  bool ok() const { return code == kWatchOk; }
};

// Host scan of a state (grains in id order): the reference the backends' check() follows.
// Overlaps are searched with a cell grid (O(N)).
WatchdogReport watchdog_scan(const State& s, const WatchdogLimits& lim = {});

// One line: what went wrong, at which step and grain, the likely cause and what to do.
std::string watchdog_message(const WatchdogReport& r, const SimParams& p);

}  // namespace tillsim
