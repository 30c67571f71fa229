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
  // Reads and checks the input, chooses the backend, locks the name in the output folder and
  // makes sure the outputs can be claimed (opt.existing); throws InputError or RunError. Writes
  // nothing but the lock and removes nothing but the partial (.tmp) files of a killed run of the
  // name: the outputs are touched first by start().
  explicit Run(const RunOptions& opt);
  // The same with the input already read and checked: load_run_input(opt), whose grains the
  // backend may read again from opt.input (Backend::upload_from_file).
  Run(const RunOptions& opt, State input);
  ~Run();
  Run(const Run&) = delete;
  Run& operator=(const Run&) = delete;

  // start(), then advance_slice() until the run ends; its summary. Throws RunError when the run
  // fails (the watchdog, a step, the disk), after recording "failed: REASON" in the status file.
  // A finished run (is_finished_run) returns at once, touching nothing.
  RunSummary execute();

  // The run in slices, for a caller that advances several runs in turn (Ensemble): start() once,
  // then advance_slice() while running(); a slice is one chunk of at most 200 steps, ending on the
  // next output time and run-log row, after which the stop rules, the watchdog and the snapshot
  // schedule are applied exactly as execute() does, so the run's outputs do not depend on what
  // the caller does between slices. A slice is begin_chunk(), advance_backend(k), end_chunk():
  // the middle part alone touches the backend's steps, so that a caller can advance the backends
  // of several runs at once. Each throws RunError after recording the failure, as execute().

  // Makes way for the outputs (--overwrite), uploads the state, writes the first
  // snapshot of a fresh run and the first run-log row. A finished run says so and ends here.
  void start();
  // Whether the run has steps left (started, not ended, not failed).
  bool running() const { return running_; }
  // The steps of the next chunk (>= 1).
  int64_t begin_chunk();
  // The backend advanced by k steps (the watchdog names a state that made a step throw).
  void advance_backend(int64_t k);
  // After the chunk: the status, the watchdog, the run log, the stop rules, the snapshot on the
  // schedule; at the end the final snapshot and the status file's end state.
  void end_chunk();
  // begin_chunk(), advance_backend(), end_chunk().
  void advance_slice();

  // How the run ended (valid once running() is false after start()).
  const RunSummary& summary() const { return sum_; }
  const std::string& name() const { return s_.name; }
  const std::string& input() const { return opt_.input; }
  Backend& backend() { return *backend_; }
  // The state the run starts from (its input, or under --continue its newest snapshot).
  const State& state() const { return s_; }

 private:
  // --continue: the state becomes the newest snapshot of the name in the output folder, if any.
  void continue_from_newest();
  // The output claim of this run (first snapshot number, fresh or continued).
  OutputClaim claim() const;
  // The outputs claimed, the state uploaded, the run's writers made.
  void open_outputs();
  // The first snapshot of a fresh run, the schedule, the clocks, the first run-log row.
  void begin_stepping();
  // After the stretch to the next output time (or a stop): the snapshot, and whether the run ends.
  void end_stretch(const std::optional<StopRequest>& stop);
  void finish();
  // The status "failed: why", best effort (the error that ended the run is what gets reported).
  void record_failure(const std::string& why) noexcept;
  // f(), recording a failure (and ending the run) before rethrowing what it throws.
  template <class F>
  void recording_failure(F&& f);
  void tell(const std::string& line) const;

  RunOptions opt_;
  State s_;
  std::unique_ptr<OutputLock> lock_;  // from before the first output is read until the end
  std::unique_ptr<Backend> backend_;
  std::unique_ptr<StatusFile> status_;
  std::unique_ptr<SnapshotWriter> snapshots_;
  std::unique_ptr<WatchdogGuard> watchdog_;
  std::unique_ptr<RunLog> log_;
  std::optional<OutputSchedule> schedule_;
  std::optional<StopRules> rules_;
  std::optional<ProgressLine> progress_;
  FluidSolveWarnings fluid_warnings_;
  RunSummary sum_;
  RunClock::time_point t0_{};  // wall-clock time stepping began
  int64_t step0_ = 0;          // the step stepping began at
  double t_next_ = 0;          // s: the end of the current stretch (an output time or t_end)
  int64_t stretch_left_ = 0;   // steps left to t_next_; 0: a new stretch begins with the next chunk
  int64_t chunk_ = 0;          // steps of the chunk begun
  bool running_ = false;
  double t_ = 0;      // backend's time after the last chunk, s
  int64_t step_ = 0;  // backend's step after the last chunk
};

}  // namespace tillsim
