// The section table of a collective write, agreed by every rank: each rank holds the sections of
// its id block (state_to_sections of it, history/offset without the leading entry except on
// rank 0); the table's order, names, dtypes and shapes are the last rank's (its block is never
// empty), the shared sections' payloads rank 0's (every other rank's must be the same), and each
// split section's length and CRC32 the concatenation of the ranks' pieces in rank order
// (crc32_combine), so that no payload is gathered in one place.
#pragma once
#include <mpi.h>

#include <cstdint>
#include <string>
#include <vector>

#include "section_split.h"
#include "tillsim/format.h"
#include "tillsim/section_table.h"

namespace tillsim::mpi {

// One section of the file and this rank's piece of it.
struct WritePart {
  SectionHeader header;  // of the whole section (global shape, length, CRC)
  SectionSplit split = SectionSplit::kShared;
  const unsigned char* data = nullptr;  // this rank's piece (shared: the whole payload)
  uint64_t bytes = 0;                   // of this rank's piece
  uint64_t offset = 0;                  // of this rank's piece in the section's payload
};

// Collective. `mine` must outlive the result (the parts point into it). Throws on every rank the
// same RunError naming `path` when the ranks' sections do not fit together.
std::vector<WritePart> agree_on_table(MPI_Comm comm, const std::string& path, const std::vector<Section>& mine,
                                      bool block_empty, uint64_t n_total);

}  // namespace tillsim::mpi
