// Snapshots of a run decomposed over MPI processes (docs/parallel.md, "Snapshots under MPI"): one
// file in the documented format (docs/format.md), written collectively with MPI-IO and byte for
// byte the file write_state writes for the same global state, and read back in contiguous blocks
// of grain ids on any number of processes (a restart may use another process count).
//
// Both functions are collective over comm: every rank calls them, with the same path. A failure on
// any rank (bad input, a damaged file, an I/O error) is thrown on every rank as the same one-line
// error, the first failing rank's (InputError for a file, RunError for a write), and never leaves a
// rank waiting in a collective call.
#pragma once
#include <mpi.h>

#include <cstdint>
#include <iosfwd>
#include <string>
#include <vector>

#include "tillsim/state.h"

namespace tillsim::mpi {

// The contiguous block of grain ids [first, first + count) that rank r of p reads and writes:
// [floor(n r / p), floor(n (r + 1) / p)). The last rank's block is never empty when n > 0.
struct IdBlock {
  uint64_t first = 0;
  uint64_t count = 0;
};
IdBlock id_block(uint64_t n_total, int rank, int n_ranks);

// Writes the global state of n_total grains to `path` atomically (PATH.tmp, MPI_File_sync, renamed
// by rank 0, the folder synced; src/atomic_file.cpp), byte for byte what write_state writes for it.
//
// Each rank passes in `local` the grains it owns, any subset in any order: row i of local.grains is
// the grain of global id ids[i] (every id in [0, n_total) owned by exactly one rank); local.history
// holds those rows' contacts (compressed rows over the local rows, partner = a global grain id or a
// wall code); local.fluid.grain_fx/fy/fz and grain_load are empty or one entry per local row (the
// same choice on every rank that owns grains). Everything else in `local` (params, time, stop,
// seed, name, the fluid grid arrays) must be the same on every rank: rank 0's is written, and a
// rank whose differs makes the write fail, naming the first differing section.
//
// Throws RunError (exit code 3) naming the path: inconsistent input, or a write that failed (the
// temporary file removed, an older file under `path` unchanged).
void write_snapshot_collective(MPI_Comm comm, const std::string& path, const State& local,
                               const std::vector<uint64_t>& ids, uint64_t n_total);

// One rank's part of a snapshot.
struct SnapshotBlock {
  // The shared parts (params, time, walls, stop, seed, name, the fluid grid arrays) and the grains
  // [first, first + count) in id order: their history (offsets from 0 over these rows, partners
  // global ids or wall codes) and their per-grain fluid arrays (empty when the file has none).
  State state;
  uint64_t first = 0;    // global id of row 0 of state.grains
  uint64_t n_total = 0;  // grains in the file
  // The global ids of the rows, first, first + 1, ...: the `ids` of write_snapshot_collective.
  std::vector<uint64_t> ids() const;
};

// Reads rank r's block id_block(N, r, p) of the grain sections, its history rows and the shared
// sections of `path` (any version this build reads, written by any number of ranks or by
// write_state). Rank 0 first reads and validates the whole file as read_state does (structure,
// checksums, every value rule); each rank then checks the checksums of what it read (the blocks of
// all ranks together cover each grain and history section). Throws InputError (exit code 2) with
// read_state's one-line message, the same on every rank.
SnapshotBlock read_snapshot_block(MPI_Comm comm, const std::string& path);
// The same with rank 0's one-line warnings of unknown sections one character from a known name on
// `warnings` (the first form: on stderr), as read_state's.
SnapshotBlock read_snapshot_block(MPI_Comm comm, const std::string& path, std::ostream& warnings);

}  // namespace tillsim::mpi
