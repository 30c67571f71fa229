#include "tillsim/run/progress.h"

#include <cmath>
#include <cstdio>
#include <iomanip>
#include <sstream>

#include "tillsim/driver.h"

namespace tillsim {

std::string format_duration(double s) {
  if (!std::isfinite(s) || s < 0) return "?";
  const long t = long(s + 0.5);
  std::ostringstream m;
  m << t / 3600 << ':' << std::setw(2) << std::setfill('0') << (t / 60) % 60 << ':' << std::setw(2) << t % 60;
  return m.str();
}

std::string progress_text(double t, double t_end, double sps, double eta_s, bool may_stop_sooner) {
  char line[256];
  std::snprintf(line, sizeof line, "t = %.6g s (%5.1f%%)  %.4g steps/s  ETA %s%s", t, 100.0 * t / t_end, sps,
                format_duration(eta_s).c_str(),
                may_stop_sooner ? " at the latest (the stop criterion may end the run sooner)" : "");
  return line;
}

ProgressLine::ProgressLine(bool quiet, double interval_s, RunClock::time_point t0, int64_t step0, bool may_stop_sooner,
                           std::string label)
    : quiet_(quiet),
      label_(label.empty() ? label : label + ": "),
      may_stop_sooner_(may_stop_sooner),
      interval_s_(interval_s),
      t0_(t0),
      last_(t0),
      step0_(step0) {}

void ProgressLine::update(RunClock::time_point now, double t, double t_end, double dt, int64_t step) {
  if (quiet_ || std::chrono::duration<double>(now - last_).count() < interval_s_) return;
  last_ = now;
  const double wall = std::chrono::duration<double>(now - t0_).count();
  const double sps = double(step - step0_) / wall;
  const double eta = (t_end - t) / dt / sps;
  const std::string line = progress_text(t, t_end, sps, eta, may_stop_sooner_);
  std::fprintf(stderr, "%s%s%s%s\n", label_.c_str(), line.c_str(), detail_.empty() ? "" : "  ", detail_.c_str());
}

std::string fluid_unconverged_warning(const BackendStatus& st, int64_t reported) {
  const long long fresh = static_cast<long long>(st.fluid_unconverged_total - reported);
  char line[400];
  std::snprintf(line, sizeof line,
                "tillsim: warning: the fluid pressure solve did not converge in %lld fluid step%s up to step %lld "
                "(%lld so far, %d in a row at its end); the last solve: scaled residual %.3g after %d sweeps",
                fresh, fresh == 1 ? "" : "s", static_cast<long long>(st.step),
                static_cast<long long>(st.fluid_unconverged_total), st.fluid_unconverged_run, double(st.fluid_residual),
                st.fluid_iterations);
  return line;
}

void FluidSolveWarnings::update(const BackendStatus& st) {
  if (st.fluid_unconverged_total <= reported_) return;
  std::fprintf(stderr, "%s\n", fluid_unconverged_warning(st, reported_).c_str());
  reported_ = st.fluid_unconverged_total;
}

std::string run_end_state(const RunSummary& sum) {
  const bool stopped = sum.signal != 0 || sum.stop_reason == "signal" || sum.stop_reason == "wall limit";
  return (stopped ? "stopped (" : "finished (") + sum.stop_reason + ")";
}

std::string run_end_text(const RunSummary& sum, double t) {
  char line[256];
  std::snprintf(line, sizeof line,
                "tillsim: %s at t = %.6g s: %lld steps in %.3f s wall, %.4g steps/s, %.4g grain-steps/s; last file ",
                run_end_state(sum).c_str(), t, static_cast<long long>(sum.steps), sum.wall_s,
                double(sum.steps) / sum.wall_s, sum.grain_steps_per_s);
  return line + sum.last_file;
}

void print_run_done(const RunSummary& sum, double t) { std::fprintf(stderr, "%s\n", run_end_text(sum, t).c_str()); }

}  // namespace tillsim
