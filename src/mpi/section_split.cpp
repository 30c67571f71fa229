#include "section_split.h"

#include <set>

#include "tillsim/format.h"

namespace tillsim::mpi {

SectionSplit split_of(const std::string& name) {
  if (name.rfind("grains/", 0) == 0 || name == "fluid/grain_force" || name == "fluid/grain_load")
    return SectionSplit::kGrainRows;
  if (name == "history/offset") return SectionSplit::kOffsetRows;
  if (name == "history/partner" || name == "history/delta_t") return SectionSplit::kContactRows;
  return SectionSplit::kShared;
}

uint64_t row_bytes(const SectionHeader& h) {
  uint64_t b = dtype_size(h.dtype);
  for (int d = 1; d < h.ndim && d < kMaxSectionDims; ++d) b *= h.shape[d];
  return b;
}

bool known_section(const std::string& name) {
  static const std::set<std::string> known = [] {
    std::set<std::string> names;
    for (const Section& s : state_to_sections(state_with_every_section())) names.insert(s.name);
    return names;
  }();
  return known.count(name) != 0;
}

}  // namespace tillsim::mpi
