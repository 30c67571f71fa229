// The Verlet list of the CUDA backend (BackendOptions::NeighbourList::Verlet): the device side of
// physics/verlet_list.h, with the CPU backend's bits.
//
// Every step, with no host synchronisation (so the steps stay in CUDA graphs):
//   kick-drift (launch_kick_drift_keys_check): each grain that has moved more than half the skin
//     since the build stores 1 in the device flag `rebuild`;
//   the rebuild, every kernel of it reading the flag first and returning at once when it is 0:
//     the cell sort on the list's wide cells (CellSorter with the flag), the reorder into the
//     other grain set and the copy back (the list keeps its grains in one set), the candidate
//     counts, their offsets (a one-block scan), the candidates in ascending id and the positions
//     x0 (verlet_count_candidates / verlet_fill_candidates);
//   the gather over the list (gather_contacts_listed), each grain's top-wall term stored by id;
//   the wall force in the chunked id order (verlet_chunk_sum: the CPU's bits), whose one-thread
//   kernel also clears the flag and counts the build.
// The host sets the flag at upload and before the fluid's grain -> grid steps (which read the cell
// bounds of the current positions), as the CPU backend forces its rebuild.
// The candidates live in a buffer sized at upload (twice the first build's count, at least
// kVerletRoomPerGrain per grain); a later build that needs more stores nothing, the gathers of its
// steps return at once, and the backend throws at the end of advance() (check()).
#pragma once
#include <cuda_runtime.h>

#include "device_buffer.cuh"
#include "device_scalars.cuh"
#include "tillsim/physics/verlet_list.h"

namespace tillsim::gpu {

// The list's device scalars.
struct VerletFlags {
  uint32_t rebuild;            // 1: this step rebuilds the list
  uint32_t overflow;           // 1 once a build found more candidates than the buffer holds
  unsigned long long needed;   // the candidates that build found
  unsigned long long builds;   // builds since upload
  unsigned long long over_at;  // the step of that build
};

class VerletStage {
 public:
  // Device bytes for n grains with room for `room` candidates (0: kVerletRoomPerGrain per grain).
  static size_t bytes_for(uint32_t n, uint64_t room = 0);
  size_t bytes() const;
  // Buffers for n grains (all but the candidates), the flag set: the next build runs.
  void resize(uint32_t n, cudaStream_t stream);
  // Room for `capacity` candidates (contents lost).
  void reserve(size_t capacity);
  size_t capacity() const { return partner_.size(); }

  uint32_t* rebuild_flag() { return &flags_.data()->rebuild; }
  VerletListView view() const;
  // flag = 1 (a one-thread kernel: graph-capturable).
  void force_rebuild(cudaStream_t stream);

  // The build, after the sort and reorder of the same flag: counts and offsets, then (once the
  // room is known) the candidates and x0.
  void count(const GrainView& v, const CellGrid& grid, Real half_skin, cudaStream_t stream);
  void fill(const GrainView& v, const CellGrid& grid, Real half_skin, const DeviceScalars* sc, cudaStream_t stream);
  // The candidate count of the last build (waits for the stream).
  uint64_t read_total(cudaStream_t stream);

  // Contact forces over the list (dt = p.dt; 0 when priming), the overflow record as launch_gather.
  void gather(const GrainView& v, const CellGrid& grid, const SimParams& p, DeviceScalars* sc, cudaStream_t stream);
  // sc->top.force from the gather's terms (write_force; false at an upload that keeps the file's
  // force), then the flag cleared and the build counted.
  void finish_step(DeviceScalars* sc, bool write_force, cudaStream_t stream);
  // The flags (waits for the stream).
  VerletFlags read_flags(cudaStream_t stream);

 private:
  uint32_t n_ = 0;
  DeviceBuffer<uint32_t> counts_;  // n + 1 (the last stays 0)
  DeviceBuffer<uint32_t> start_;   // n + 1
  DeviceBuffer<uint32_t> partner_;
  DeviceBuffer<Real> x0_[3];
  DeviceBuffer<Real> wall_by_id_;  // each grain's top-wall term, id order
  DeviceBuffer<Real> partial_;     // verlet_sum_chunks(n) chunk sums
  DeviceBuffer<VerletFlags> flags_;
};

}  // namespace tillsim::gpu
