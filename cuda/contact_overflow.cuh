// The max_contacts overflow record written by the contact gathers (one thread per grain calls it).
#pragma once
#include "device_scalars.cuh"

namespace tillsim::gpu {

// Records grain `id` with `count` contacts when count exceeds max_contacts. Only the first
// overflowing step is kept: later steps see an earlier step and skip; within a step the smallest id.
__device__ inline void record_contact_overflow(DeviceScalars* sc, uint32_t id, uint32_t count, int32_t max_contacts) {
  if (count <= uint32_t(max_contacts)) return;
  const unsigned long long step = static_cast<unsigned long long>(sc->step);
  if (sc->overflow.step >= step) {
    atomicMin(&sc->overflow.step, step);
    atomicMin(&sc->overflow.id_count, (static_cast<unsigned long long>(id) << 32) | count);
  }
}

}  // namespace tillsim::gpu
