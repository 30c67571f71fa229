// The cell sort: (cell, id) keys -> CUB radix sort -> gather of every moved grain array and of the
// contact history into the new slot order -> cell start/end. Slots are ordered by (cell, id), a
// function of the state alone, as in the CPU backend.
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
  const uint32_t* cell_end() const { return cells_.data() + n_cells_; }

  // Sort the keys, write slot s of `dst` from slot order[s] of `src` (moved fields: position,
  // radius, velocities, angles, flags, id), copy each slot's history from `hist` into `prev` in
  // the new order, and fill the cell bounds. Forces, torques and contact counts are not moved:
  // the contact stage that follows rewrites them.
  void sort_and_reorder(const GrainView& src, const GrainView& dst, const HistoryBuffers& hist,
                        const HistoryBuffers& prev, int32_t max_contacts, cudaStream_t stream);

 private:
  uint32_t n_ = 0, n_cells_ = 0;
  int32_t id_bits_ = 1, key_bits_ = 2;
  DeviceBuffer<unsigned long long> keys_[2];
  DeviceBuffer<uint32_t> slots_[2];
  DeviceBuffer<uint32_t> cells_;  // start[n_cells] then end[n_cells]
  DeviceBuffer<unsigned char> temp_;
};

}  // namespace tillsim::gpu
