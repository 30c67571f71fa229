// The run's watchdog guard, checked after every chunk of steps and so before any snapshot: a
// diverged state is never written as a snapshot (the last good one stays the newest); it goes to
// NAME.crash.bin for inspection and the run stops with a RunError naming the problem (which the
// Run records in the status file).
#pragma once
#include <string>

#include "tillsim/backend.h"
#include "tillsim/state.h"
#include "tillsim/watchdog.h"

namespace tillsim {

class WatchdogGuard {
 public:
  // `input`: the run's input file, named as the last good state before the first snapshot. The
  // backend must outlive the guard.
  WatchdogGuard(Backend& backend, const std::string& output_dir, const std::string& name, std::string input);
  // Throws RunError when the backend's state has a problem; `s`: the run's host state (the last
  // snapshot's), `last_file`: the last snapshot written, `failed_step`: the message of a step
  // that threw, or null.
  void check(const State& s, const std::string& last_file, const char* failed_step = nullptr) const;

 private:
  Backend& backend_;
  std::string crash_path_, input_;
  WatchdogLimits limits_;
};

}  // namespace tillsim
