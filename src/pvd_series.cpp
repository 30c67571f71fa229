// The collection of a .pvd series; its XML is read and written in src/pvd_xml.cpp (VTK builds)
// or refused in src/vtk_unavailable.cpp.
#include "tillsim/pvd_series.h"

#include <algorithm>
#include <filesystem>

namespace tillsim {

namespace {

bool entry_less(const PvdEntry& a, const PvdEntry& b) {
  if (a.time != b.time) return a.time < b.time;
  if (a.part != b.part) return a.part < b.part;
  return a.file < b.file;
}

}  // namespace

void PvdSeries::load_existing(double t_max) {
  std::error_code ec;
  if (!std::filesystem::exists(path_, ec)) return;
  for (const PvdEntry& e : read(path_))
    if (e.time <= t_max) add(e.time, e.file, e.part);
}

void PvdSeries::add(double time, const std::string& file, int part) {
  for (PvdEntry& e : entries_) {
    if (e.file == file && e.part == part) {
      e.time = time;
      return;
    }
  }
  entries_.push_back({time, file, part});
}

std::vector<PvdEntry> PvdSeries::entries() const {
  std::vector<PvdEntry> e = entries_;
  std::stable_sort(e.begin(), e.end(), entry_less);
  return e;
}

}  // namespace tillsim
