// Launchers of the per-grain kernels (integration, contact gather) and of the one-thread top-wall
// kernels. Each kernel is thin: index, load, call the TILLSIM_HD physics, store.
#pragma once
#include <cuda_runtime.h>

#include "device_scalars.cuh"
#include "tillsim/physics/grain_view.h"
#include "tillsim/physics/verlet_list.h"

namespace tillsim::gpu {

// Sort keys and slot indices of every grain at its current position (no motion).
void launch_cell_keys(const GrainView& v, const CellGrid& grid, int32_t id_bits, unsigned long long* keys,
                      uint32_t* slots, cudaStream_t stream);

// Optionally the second half kick of the previous step (finish_first), then the first half of
// this step (kick_drift), then the sort keys at the new positions.
void launch_kick_drift_keys(const GrainView& v, const SimParams& p, const CellGrid& grid, int32_t id_bits,
                            bool finish_first, unsigned long long* keys, uint32_t* slots, cudaStream_t stream);

// launch_kick_drift_keys, and the Verlet list's rebuild test at the new positions: *rebuild = 1
// when some grain has moved more than half the skin since the build (|d|^2 > half_skin2, m^2).
void launch_kick_drift_keys_check(const GrainView& v, const SimParams& p, const CellGrid& grid, int32_t id_bits,
                                  bool finish_first, unsigned long long* keys, uint32_t* slots,
                                  const VerletListView& list, Real half_skin2, uint32_t* rebuild,
                                  cudaStream_t stream);

// Contact forces of every grain (dt = p.dt; 0 when priming), with the planes in sc->walls;
// records the first max_contacts overflow in sc->overflow. Each grain updates its own history
// column (v.h_col) in place (HistoryColumn).
void launch_gather(const GrainView& v, const CellGrid& grid, const SimParams& p, DeviceScalars* sc,
                   cudaStream_t stream);

// Move history column v.h_col[s] to column s for every slot and reset h_col to the identity, one
// row of n entries at a time through `scratch` (n Reals): locality only, results do not change.
void launch_compact_history(const GrainView& v, int32_t max_contacts, Real* scratch, cudaStream_t stream);

// Second half kick of every grain.
void launch_finish_kick(const GrainView& v, const SimParams& p, cudaStream_t stream);

// Top wall, one thread. first_half: half kick + drift at sc->t, then the planes of the step.
// second_half: clock += dt, half kick at the new time. Both: second half of one step, then first
// half of the next.
void launch_top_wall(DeviceScalars* sc, const SimParams& p, bool second_half, bool first_half, cudaStream_t stream);

// Planes of the current top wall state, without moving it (priming at upload).
void launch_make_walls(DeviceScalars* sc, const SimParams& p, cudaStream_t stream);

}  // namespace tillsim::gpu
