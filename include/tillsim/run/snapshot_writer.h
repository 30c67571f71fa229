// The snapshot writer of a run: the backend's state as the next NAME.outputNNNNN.bin, the VTK
// frames beside it (--vtk) and the status file naming it.
#pragma once
#include <memory>
#include <string>

#include "tillsim/backend.h"
#include "tillsim/run/status_file.h"
#include "tillsim/state.h"

namespace tillsim {

class VtkRunWriter;
struct RunOptions;

class SnapshotWriter {
 public:
  // `s`: the run's host state as uploaded (its step and file_index tell a fresh run from a
  // continued one, for the VTK series). The backend and status file must outlive the writer.
  SnapshotWriter(Backend& backend, const StatusFile& status, const RunOptions& opt, const State& s);
  ~SnapshotWriter();
  // Writes the backend's state as snapshot s.time.file_index (which it counts on: the file records
  // the index of the next snapshot to write), through Backend::write_snapshot; with VTK frames or
  // the pore pressure the state is downloaded into `s` and written here. Either way the top wall
  // and clock of `s` become the backend's.
  void write(State& s);
  // The newest snapshot written, empty before the first.
  const std::string& last_file() const { return last_file_; }
  // The step whose state is on disk last: the newest snapshot's, else the input's.
  int64_t last_step() const { return last_step_; }

 private:
  Backend& backend_;
  const StatusFile& status_;
  std::string output_dir_;
  std::unique_ptr<VtkRunWriter> vtk_;
  std::string last_file_;
  int64_t last_step_ = 0;
};

}  // namespace tillsim
