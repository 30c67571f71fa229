// How the sections of a snapshot are split among the ranks of a collective read or write: the
// sections with a row per grain (grains/*, fluid/grain_*) and per contact (history/partner,
// history/delta_t) are split at the ranks' grain-id blocks, history/offset at the same blocks
// (each rank its grains' end offsets, rank 0 also the leading 0), and every other section is
// shared (written by rank 0, read by every rank).
#pragma once
#include <cstdint>
#include <string>

#include "tillsim/section_table.h"

namespace tillsim::mpi {

enum class SectionSplit { kShared, kGrainRows, kOffsetRows, kContactRows };

// The split of a section of this name (a section this build does not know is shared).
SectionSplit split_of(const std::string& name);

// Bytes of one row of a split section (along its first dimension).
uint64_t row_bytes(const SectionHeader& h);

// Whether this build knows a section of this name (the sections state_to_sections can write).
bool known_section(const std::string& name);

}  // namespace tillsim::mpi
