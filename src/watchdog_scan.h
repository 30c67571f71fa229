// The watchdog's scan of a range of slots (SlotMask) in pieces that combine over processes: each
// piece's result is a key whose minimum (or, for the overlap, maximum) over any split of the
// grains is the whole scan's, so the CPU backend (every slot) and each rank of a decomposed run
// (its own grains, reduced over the ranks) report the same problem, grain and partner.
#pragma once
#include <cstdint>

#include "cpu_stages.h"
#include "tillsim/watchdog.h"

namespace tillsim {

constexpr uint64_t kNoWatchKey = UINT64_MAX;

// The grain problem of the mask's slots with the lowest code, then the lowest id:
// (code << 32) | id, or kNoWatchKey.
uint64_t watchdog_first_grain_problem(const GrainView& v, const SimParams& p, const WatchdogLimits& lim, SlotMask m);
// The report of grain problem `key` at slot s (r's step and t are left as they are).
void watchdog_grain_report(WatchdogReport& r, uint64_t key, const GrainView& v, uint32_t s, const SimParams& p,
                           const WatchdogLimits& lim);

// The largest overlap ratio (overlap / smaller radius) of the mask's slots, 0 for none. Needs the
// cell bounds of the last sort (sort_and_bin), whose cells reach every touching partner.
Real watchdog_worst_overlap(const GrainView& v, const CellGrid& grid, const WallSet& walls, SlotMask m);
// Of the mask's slots whose overlap ratio is `worst`, the first in the order of one process's
// slots, (cell of the last sort, id): (cell << 32) | id, or kNoWatchKey.
uint64_t watchdog_first_overlap(const GrainView& v, const CellGrid& grid, const WallSet& walls, SlotMask m, Real worst);
// The report of the overlap `worst` of slot s.
void watchdog_overlap_report(WatchdogReport& r, const GrainView& v, uint32_t s, const CellGrid& grid,
                             const WallSet& walls, Real worst, const WatchdogLimits& lim);

// The slot of the mask holding grain `id`; v.n when none does.
uint32_t slot_of_id(const GrainView& v, uint32_t id, SlotMask m);

}  // namespace tillsim
