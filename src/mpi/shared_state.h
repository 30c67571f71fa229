// The parts of a state that are the same on every rank of a decomposed run: everything but the
// grains, their history and their per-grain fluid arrays (params, time, stop, seed, name, the
// fluid grid arrays). A collective snapshot writes rank 0's and checks that every rank has it.
#pragma once
#include <mpi.h>

#include <algorithm>
#include <cstdint>

#include "tillsim/state.h"

namespace tillsim::mpi {

// Rank 0's elements of v (a vector or string of trivially copyable elements) to every rank, in
// pieces of at most 1 GiB (MPI's int counts). Collective.
template <class Vector>
void broadcast_elements(MPI_Comm comm, Vector& v) {
  uint64_t n = v.size();
  MPI_Bcast(&n, 1, MPI_UINT64_T, 0, comm);
  v.resize(size_t(n));
  auto* bytes = reinterpret_cast<unsigned char*>(v.data());
  const uint64_t total = n * sizeof(typename Vector::value_type);
  constexpr uint64_t kPiece = uint64_t(1) << 30;
  for (uint64_t at = 0; at < total; at += kPiece)
    MPI_Bcast(bytes + at, int(std::min(kPiece, total - at)), MPI_BYTE, 0, comm);
}

// Everything of `s` but its grains, history and per-grain fluid arrays.
State shared_part(const State& s);

// Rank 0's shared part of `s` (shared_part) into `s` on every rank. Collective.
void broadcast_shared_part(MPI_Comm comm, State& s);

}  // namespace tillsim::mpi
