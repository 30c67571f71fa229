// Collective MPI-IO of scattered byte ranges: each rank reads or writes its own list of pieces
// (file offset, memory, length) in one MPI_File_read_at_all / MPI_File_write_at_all, through a file
// view and a memory type built from the list (so that MPI-IO can merge the ranks' pieces into
// large contiguous requests).
#pragma once
#include <mpi.h>

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace tillsim::mpi {

struct FilePiece {
  uint64_t offset = 0;  // in the file, bytes
  void* data = nullptr;
  size_t bytes = 0;
};

// Collective: every rank of the file's communicator calls it, with its own pieces (any number,
// empty ones allowed), sorted by offset and not overlapping. Returns "" on success, else what
// failed on this rank (agree on it with on_every_rank's agreement before going on).
std::string write_pieces(MPI_File fh, const std::vector<FilePiece>& pieces);
std::string read_pieces(MPI_File fh, const std::vector<FilePiece>& pieces);

}  // namespace tillsim::mpi
