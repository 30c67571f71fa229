// Scalars that live on the device next to the grains, so that advance(n) runs without host
// synchronisation: the top wall, the planes of the current step, the clock and the overflow record.
#pragma once
#include "tillsim/params.h"
#include "tillsim/physics/walls.h"

namespace tillsim::gpu {

// First grain (smallest id) of the first step whose contact count exceeded max_contacts.
// Both words stay ~0 while no overflow happened.
struct OverflowRecord {
  unsigned long long step;      // step count at the contact stage that overflowed
  unsigned long long id_count;  // (grain id << 32) | contact count
};
constexpr unsigned long long kNoOverflow = ~0ull;

struct DeviceScalars {
  TopWall top;    // top wall state (force: grain force of the last contact stage)
  WallSet walls;  // planes the next contact stage uses
  double t;       // simulated time, s (the double clock, physics/clock.h)
  int64_t step;   // steps since t = 0
  OverflowRecord overflow;
};

// Sort key of a grain: cell in the high bits, id in the low `id_bits`, so that an ascending
// sort orders slots by (cell, id) exactly as the CPU backend does.
TILLSIM_HD inline unsigned long long cell_sort_key(uint32_t cell, uint32_t id, int32_t id_bits) {
  return (static_cast<unsigned long long>(cell) << id_bits) | id;
}

}  // namespace tillsim::gpu
