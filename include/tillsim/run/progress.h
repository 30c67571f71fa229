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

// "t = ... s (...%)  ... steps/s  ETA h:mm:ss  DETAIL", at most once per interval of wall-clock time.
class ProgressLine {
 public:
  // From wall-clock time t0 at step step0; `interval_s`: wall-clock s between lines.
  ProgressLine(bool quiet, double interval_s, RunClock::time_point t0, int64_t step0);
  // After a chunk ending at time t (s) and step `step`, of a run to t_end with step dt (s).
  void update(RunClock::time_point now, double t, double t_end, double dt, int64_t step);
  // Text appended to the following lines (the run log's last row: RunLog::progress_text).
  void set_detail(std::string detail) { detail_ = std::move(detail); }

 private:
  bool quiet_;
  std::string detail_;
  double interval_s_;
  RunClock::time_point t0_, last_;
  int64_t step0_;
};

// A warning for each chunk with new unconverged fluid solves: never silent (the backend stops
// the run later, after too many in a row).
class FluidSolveWarnings {
 public:
  void update(const BackendStatus& st);

 private:
  int64_t reported_ = 0;  // unconverged fluid steps already warned about
};

// "tillsim: done (REASON) at t = ... s: ..." at the end of a run ending at time t (s).
void print_run_done(const RunSummary& sum, double t);

}  // namespace tillsim
