// A ParaView time series (.pvd collection): one DataSet entry per frame, the simulated time as
// its `timestep`. Its XML goes through VTK's XML library (src/pvd_xml.cpp; builds without VTK
// refuse like the other VTK writers); written atomically (temporary file + rename) so that a
// crashed run still leaves a readable series.
#pragma once
#include <string>
#include <vector>

namespace tillsim {

struct PvdEntry {
  double time = 0;   // simulated time, s (the `timestep` attribute)
  std::string file;  // path relative to the .pvd's folder
  int part = 0;
};

class PvdSeries {
 public:
  explicit PvdSeries(std::string path) : path_(std::move(path)) {}

  // Adds the entries of an existing .pvd at path() (if any) whose time is at most `t_max`.
  void load_existing(double t_max);
  // Adds a frame; an entry with the same file is replaced.
  void add(double time, const std::string& file, int part = 0);
  // Writes path() atomically, entries sorted by time (then file).
  void write() const;

  const std::string& path() const { return path_; }
  std::vector<PvdEntry> entries() const;  // sorted as written

  // The DataSet entries of a .pvd (any well-formed VTK Collection file). Throws InputError naming
  // the file when it cannot be read or is not a collection.
  static std::vector<PvdEntry> read(const std::string& path);

 private:
  std::string path_;
  std::vector<PvdEntry> entries_;
};

}  // namespace tillsim
