#include "tillsim/run.h"

#include <algorithm>
#include <cmath>
#include <iostream>

#include "tillsim/error.h"
#include "tillsim/fluid.h"
#include "tillsim/output_dir.h"
#include "tillsim/vtk_writer.h"

namespace tillsim {

namespace {

constexpr int64_t kChunk = 200;  // steps between checks of the stop rules, the watchdog and the clock

}  // namespace

Run::Run(const RunOptions& opt) : opt_(opt), s_(load_run_input(opt)) {
  if (opt_.vtk) require_vtk();  // refuse before running, not at the first snapshot
  backend_ = choose_backend(opt_, s_);
  if (s_.params.fluid.enabled) {
    const std::string w = fluid_stiffness_warning(s_);
    if (!w.empty()) std::cerr << "tillsim: " << w << "\n";
  }
  if (!opt_.quiet)
    std::cerr << "tillsim: " << s_.grains.size() << " grains, dt = " << s_.params.dt << " s, backend "
              << backend_->description() << "\n";
  prepare_output_dir(opt_.output_dir, "--output-dir");
  backend_->upload(s_);
  status_ = std::make_unique<StatusFile>(opt_.output_dir, s_.name, backend_->name());
  snapshots_ = std::make_unique<SnapshotWriter>(*backend_, *status_, opt_, s_);
  watchdog_ = std::make_unique<WatchdogGuard>(*backend_, *status_, opt_.output_dir, s_.name, opt_.input);
}

Run::~Run() = default;

RunSummary Run::execute() {
  const double dt = double(s_.params.dt);
  const double file_dt = double(s_.time.file_dt);
  // A fresh run writes its initial state as snapshot 0; a continued run numbers on.
  if (s_.time.step == 0 && s_.time.file_index == 0) snapshots_->write(s_);
  s_.time.file_index = OutputSchedule::first_file_index(s_.time.file_index, double(s_.time.t), dt, file_dt);
  OutputSchedule schedule(double(s_.time.t), dt, file_dt);

  const auto t0 = RunClock::now();
  const int64_t step0 = s_.time.step;
  StopRules rules(s_, opt_, t0);
  ProgressLine progress(opt_.quiet, opt_.progress_interval_s, t0, step0);
  sum_.stop_reason = "t_end";
  t_ = double(s_.time.t);
  step_ = s_.time.step;
  while (!rules.at_end(t_, double(s_.time.t_end))) {
    const double t_next = schedule.next_stop(double(s_.time.t_end));
    const std::optional<StopRequest> stop = advance_to(t_next, rules, progress);
    if (schedule.reached(t_, t_next) || stop) snapshots_->write(s_);
    schedule.advance(t_);
    if (stop) {
      sum_.stop_reason = stop->reason;
      sum_.signal = stop->signal;
      break;
    }
  }
  if (s_.time.step != step_) snapshots_->write(s_);  // never end without the final state on disk
  finish(t0, step0);
  return sum_;
}

std::optional<StopRequest> Run::advance_to(double t_next, StopRules& rules, ProgressLine& progress) {
  const double dt = double(s_.params.dt);
  int64_t n = int64_t(std::ceil((t_next - t_) / dt - 1e-6));
  if (n < 1) n = 1;
  while (n > 0) {
    const int64_t k = std::min(n, kChunk);
    const BackendStatus st = advance_chunk(k);
    n -= k;
    fluid_warnings_.update(st);
    const auto now = RunClock::now();
    const std::optional<StopRequest> stop = rules.after_chunk(s_, st, now);
    progress.update(now, t_, double(s_.time.t_end), dt, step_);
    if (stop) return stop;
  }
  return std::nullopt;
}

BackendStatus Run::advance_chunk(int64_t k) {
  try {
    backend_->advance(k);
  } catch (const RunError& e) {
    // a diverged state is named by the watchdog (NaN grains overflow contacts)
    watchdog_->check(s_, snapshots_->last_file(), e.what());
    throw;
  }
  const BackendStatus st = backend_->status();
  t_ = double(st.t);
  step_ = st.step;
  watchdog_->check(s_, snapshots_->last_file());
  return st;
}

void Run::finish(RunClock::time_point t0, int64_t step0) {
  const double wall = std::chrono::duration<double>(RunClock::now() - t0).count();
  sum_.last_file = snapshots_->last_file();
  sum_.steps = step_ - step0;
  sum_.wall_s = wall;
  sum_.grain_steps_per_s = wall > 0 ? double(sum_.steps) * double(s_.grains.size()) / wall : 0;
  status_->write(s_, sum_.last_file, "finished (" + sum_.stop_reason + ")");
  if (!opt_.quiet) print_run_done(sum_, t_);
}

}  // namespace tillsim
