// A run of the simulation, made of its parts: the input read and checked, the backend, the lock
// on its name in the output folder, the output schedule, the snapshot writer, the watchdog guard,
// the run log, the stop rules and the progress lines. run_simulation (tillsim/driver.h) is
// Run(opt).execute().
#pragma once
#include <memory>
#include <optional>
#include <string>

#include "tillsim/backend.h"
#include "tillsim/driver.h"
#include "tillsim/run/output_lock.h"
#include "tillsim/run/output_schedule.h"
#include "tillsim/run/progress.h"
#include "tillsim/run/run_log.h"
#include "tillsim/run/snapshot_writer.h"
#include "tillsim/run/status_file.h"
#include "tillsim/run/stop_rules.h"
#include "tillsim/run/watchdog_guard.h"
#include "tillsim/state.h"

namespace tillsim {

// The input of opt.input with the options applied (--t-end, the time step), checked; throws
// InputError naming what is wrong.
State load_run_input(const RunOptions& opt);

// The backend asked for, or the CPU under auto when it cannot run the state's pore-pressure
// stage; throws RunError when the one asked for cannot.
std::unique_ptr<Backend> choose_backend(const RunOptions& opt, const State& s);

// Whether s is a fresh input (step 0, no snapshot written), not a snapshot of a run.
bool is_fresh_input(const State& s);
// Whether the clock of s is within half a step of its end time: no step left to take.
bool at_end_time(const State& s);

// Whether state s is the end of a finished run: a snapshot (not a fresh input) at its end time,
// or one the strain-rate criterion stopped. Running it again would do nothing.
bool is_finished_run(const State& s);

class Run {
 public:
  // Reads and checks the input, chooses the backend, locks the name in the output folder, makes
  // way for the outputs (opt.existing) and uploads the state to the backend; throws InputError
  // or RunError before any output is written.
  explicit Run(const RunOptions& opt);
  ~Run();
  Run(const Run&) = delete;
  Run& operator=(const Run&) = delete;

  // Steps to the end time or a stop rule, writing the snapshots on the schedule and a final one;
  // throws RunError when the run fails (the watchdog, a step, the disk), after recording
  // "failed: REASON" in the status file. A finished run (is_finished_run) returns at once,
  // touching nothing.
  RunSummary execute();

 private:
  // --continue: the state becomes the newest snapshot of the name in the output folder, if any.
  void continue_from_newest();
  // The time loop: snapshots on the schedule, the stop rules, the final snapshot.
  void run_to_end();
  // Steps to time t_next (s) in chunks; the stop rule that ended it early, if any.
  std::optional<StopRequest> advance_to(double t_next, StopRules& rules, ProgressLine& progress);
  // One chunk of k steps, then the watchdog; updates t_ and step_.
  BackendStatus advance_chunk(int64_t k);
  void finish(RunClock::time_point t0, int64_t step0);
  // The status "failed: why", best effort (the error that ended the run is what gets reported).
  void record_failure(const std::string& why) const noexcept;
  void tell(const std::string& line) const;

  RunOptions opt_;
  State s_;
  std::unique_ptr<OutputLock> lock_;  // from before the first output is read until the end
  std::unique_ptr<Backend> backend_;
  std::unique_ptr<StatusFile> status_;
  std::unique_ptr<SnapshotWriter> snapshots_;
  std::unique_ptr<WatchdogGuard> watchdog_;
  std::unique_ptr<RunLog> log_;
  FluidSolveWarnings fluid_warnings_;
  RunSummary sum_;
  double t_ = 0;      // backend's time after the last chunk, s
  int64_t step_ = 0;  // backend's step after the last chunk
};

}  // namespace tillsim
