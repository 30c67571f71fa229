// The status file OUTPUT_DIR/NAME.status: time, progress, last snapshot, run state and backend,
// one "key value" per line, for batch scripts and tillsim.run.read_status.
#pragma once
#include <string>

#include "tillsim/state.h"

namespace tillsim {

class StatusFile {
 public:
  // `backend`: the one that ran (cpu or cuda), so that `--backend auto` still says which.
  StatusFile(const std::string& output_dir, const std::string& name, std::string backend);
  // Written to a temporary name and renamed, so a reader never sees a partial status file
  // (when the disk is too full for a new file, written over the old one in place); throws
  // RunError when it cannot be written. `state`: "running", "finished (REASON)", "stopped
  // (REASON)", "failed: REASON" (one line).
  void write(const State& s, const std::string& last_file, const std::string& state) const;
  // The file's text.
  std::string text(const State& s, const std::string& last_file, const std::string& state) const;
  const std::string& path() const { return path_; }

 private:
  std::string path_, backend_;
};

}  // namespace tillsim
