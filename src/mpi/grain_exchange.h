// The grains of a collective write moved from the ranks that own them to the ranks of their id
// blocks (MPI_Alltoallv), with their contact history and per-grain fluid arrays, so that each rank
// then holds a contiguous piece of every grain and history section in id order.
#pragma once
#include <mpi.h>

#include <cstdint>
#include <string>
#include <vector>

#include "tillsim/mpi/snapshot_io.h"
#include "tillsim/state.h"

namespace tillsim::mpi {

// Which per-grain fluid arrays travel (decided for all ranks: the same on every rank).
struct FluidRows {
  bool force = false;  // fluid.grain_fx/fy/fz
  bool load = false;   // fluid.grain_load
};

// Checks this rank's part of the input (sizes, ids below n_total, the history's offsets), throwing
// RunError naming `path`. Local: no collective calls.
void check_owned_grains(const std::string& path, const State& local, const std::vector<uint64_t>& ids, uint64_t n_total,
                        FluidRows rows);

// Collective: the grains of every rank's `local` (rows named by `ids`) arrive at the rank of their
// id block. `block` gets them in id order: block.grains, block.history (offsets from 0 over the
// block, partners as given) and, as `rows` says, block.fluid's per-grain arrays; the rest of
// `block` is left as it is. Each id of this rank's block must arrive exactly once, else every rank
// throws RunError naming `path`.
void gather_id_block(MPI_Comm comm, const std::string& path, const State& local, const std::vector<uint64_t>& ids,
                     uint64_t n_total, FluidRows rows, State& block);

}  // namespace tillsim::mpi
