// The run's lines on stderr: progress with speed and time left, fluid-solve warnings, the summary.
#pragma once
#include <chrono>
#include <cstdint>
#include <string>
#include <utility>

#include "tillsim/backend.h"

namespace tillsim {

struct RunSummary;

// h:mm:ss of a duration in s ("?" when not finite or negative).
std::string format_duration(double s);

using RunClock = std::chrono::steady_clock;

// "t = ... s (...%)  ... steps/s  ETA h:mm:ss" at time t of a run to t_end (s), `sps` steps per
// wall-clock s, `eta_s` wall-clock s to t_end; `may_stop_sooner`: a stop criterion may end the
// run before t_end (the ETA is then an upper bound, and the line says so).
std::string progress_text(double t, double t_end, double sps, double eta_s, bool may_stop_sooner);

// That line at most once per interval of wall-clock time.
class ProgressLine {
 public:
  // From wall-clock time t0 at step step0; `interval_s`: wall-clock s between lines;
  // `may_stop_sooner`: as for progress_text; `label`: put before each line with ": " (none when
  // empty), to tell the lines of several runs apart.
  ProgressLine(bool quiet, double interval_s, RunClock::time_point t0, int64_t step0, bool may_stop_sooner = false,
               std::string label = {});
  // After a chunk ending at time t (s) and step `step`, of a run to t_end with step dt (s).
  void update(RunClock::time_point now, double t, double t_end, double dt, int64_t step);
  // Text appended to the following lines (the run log's last row: RunLog::progress_text).
  void set_detail(std::string detail) { detail_ = std::move(detail); }

 private:
  bool quiet_;
  std::string label_;
  std::string detail_;
  bool may_stop_sooner_;
  double interval_s_;
  RunClock::time_point t0_, last_;
  int64_t step0_;
};

// The warning of a chunk that ended at st.step with unconverged fluid solves beyond the
// `reported` ones: how many, the count so far and in a row, and the chunk's last solve (which may
// have converged again: the backend keeps only the last solve's figures).
std::string fluid_unconverged_warning(const BackendStatus& st, int64_t reported);

// A warning for each chunk with new unconverged fluid solves: never silent (the backend stops
// the run later, after too many in a row).
class FluidSolveWarnings {
 public:
  void update(const BackendStatus& st);

 private:
  int64_t reported_ = 0;  // unconverged fluid steps already warned about
};

// How a run ended, for the status file and the end line: "finished (t_end)", "finished (strain
// rate)", "stopped (signal)", "stopped (wall limit)" (the stopped ones are incomplete).
std::string run_end_state(const RunSummary& sum);

// "tillsim: finished (REASON) at t = ... s: ..." (or "stopped (...)") at the end of a run ending
// at time t (s).
std::string run_end_text(const RunSummary& sum, double t);
void print_run_done(const RunSummary& sum, double t);

}  // namespace tillsim
