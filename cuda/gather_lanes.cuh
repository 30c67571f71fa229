// The multi-lane contact gather: a group of 8, 16 or 32 lanes of one warp per grain, for systems
// too small to fill the GPU with one thread per grain (launch_gather in grain_kernels.cuh).
#pragma once
#include <cuda_runtime.h>

#include <cstddef>

#include "device_scalars.cuh"
#include "tillsim/physics/grain_view.h"

namespace tillsim::gpu {

// True when `lanes` is a lane count the multi-lane gather is built for (8, 16, 32).
bool gather_lanes_supported(int lanes);

// Shared memory per block of the multi-lane gather, bytes (it must stay within the 48 KB default).
size_t gather_lanes_shared_bytes(int lanes, int32_t max_contacts);

// Same contract and results, bit for bit, as launch_gather: forces, torques, wall force, contact
// counts, the new history in each grain's column, the overflow record.
void launch_gather_lanes(int lanes, const GrainView& v, const CellGrid& grid, const SimParams& p, DeviceScalars* sc,
                         cudaStream_t stream);

}  // namespace tillsim::gpu
