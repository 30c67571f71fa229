// The cell sort: (cell, id) keys -> counting sort by cell (count, scan, scatter, then each cell's
// grains by id) -> gather of every moved grain array into the new slot order; the scan gives the
// cell bounds. Slots are ordered by (cell, id), a function of the state
// alone, as in the CPU backend. The contact history stays in place: each grain's column index
// (h_col) moves with it.
#pragma once
#include <cuda_runtime.h>

#include "device_buffer.cuh"
#include "device_scalars.cuh"
#include "tillsim/physics/grain_view.h"

namespace tillsim::gpu {

class CellSorter {
 public:
  // Buffers for n grains and n_cells cells.
  void resize(uint32_t n, uint32_t n_cells);
  static size_t bytes_for(uint32_t n, uint32_t n_cells);
  size_t bytes() const;

  int32_t id_bits() const { return id_bits_; }
  // Where the key kernels write (cell, id) keys and slot indices.
  unsigned long long* keys() { return keys_[0].data(); }
  uint32_t* slots() { return slots_[0].data(); }
  const uint32_t* cell_start() const { return cells_.data(); }
  const uint32_t* cell_end() const { return cells_.data() + 1; }  // end of cell c = start of c + 1

  // Order the grains by key: count grains per cell, scan, scatter, then sort each cell's few
  // grains by id, which makes the order independent of the atomics. `when`: null, or a device
  // flag; while it is 0 every kernel of the sort returns at once (the Verlet list sorts only at a
  // rebuild, from kernels a CUDA graph replays every step), and the cell bounds stay as they were.
  void sort(cudaStream_t stream, const uint32_t* when = nullptr);
  // Then write slot s of `dst` from slot order[s] of `src` (the Moved fields of grain_fields.h: position, radius,
  // velocities, angles, flags, id, history column); the sort's scan holds the cell bounds. Forces, torques and
  // contact counts are not moved: the contact stage that follows rewrites them. The history table
  // is not moved either: slot s finds its column at h_col[s].
  void reorder(const GrainView& src, const GrainView& dst, cudaStream_t stream, const uint32_t* when = nullptr);
  // Every Moved field of slot s from `src` into slot s of `dst` (the Verlet list keeps its grains
  // in one set: after a reorder into the other set they come back), skipped as sort() is.
  void copy_moved(const GrainView& src, const GrainView& dst, cudaStream_t stream, const uint32_t* when);

 private:
  uint32_t n_ = 0, n_cells_ = 0;
  int32_t id_bits_ = 1;
  DeviceBuffer<unsigned long long> keys_[2];
  DeviceBuffer<uint32_t> slots_[2];
  // start[n_cells + 1] (end = start + 1), then the per-cell counts[n_cells + 1].
  DeviceBuffer<uint32_t> cells_;
  DeviceBuffer<unsigned char> temp_;  // the scan's
};

}  // namespace tillsim::gpu
