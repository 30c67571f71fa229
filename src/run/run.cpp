#include "tillsim/run.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <iostream>

#include "tillsim/error.h"
#include "tillsim/fluid.h"
#include "tillsim/output_dir.h"
#include "tillsim/vtk_writer.h"

namespace tillsim {

namespace {

// Steps between checks of the stop rules, the watchdog and the clock (fewer where a chunk ends on
// a run-log row).
constexpr int64_t kChunk = 200;

// The number of the first snapshot a run of s writes: 0 for a fresh input, else the one after
// the snapshot's own (OutputSchedule::first_file_index).
int64_t first_output_index(const State& s) {
  if (is_fresh_input(s)) return 0;
  return OutputSchedule::first_file_index(s.time.file_index, double(s.time.t), double(s.params.dt),
                                          double(s.time.file_dt));
}

}  // namespace

bool is_fresh_input(const State& s) { return s.time.step == 0 && s.time.file_index == 0; }

bool at_end_time(const State& s) { return s.time.t >= s.time.t_end - Real(0.5) * s.params.dt; }

bool is_finished_run(const State& s) {
  if (is_fresh_input(s)) return false;
  const bool at_end = at_end_time(s);
  const bool strain_rate_stop = s.stop.enabled && s.stop.below_since >= 0;
  return at_end || strain_rate_stop;
}

Run::Run(const RunOptions& opt) : opt_(opt), s_(load_run_input(opt)) {
  if (opt_.vtk) require_vtk();  // refuse before running, not at the first snapshot
  backend_ = choose_backend(opt_, s_);
  prepare_output_dir(opt_.output_dir, "--output-dir");
  lock_ = std::make_unique<OutputLock>(opt_.output_dir, s_.name);  // before any output is read or written
  tell(lock_->note());
  if (opt_.existing == ExistingOutputs::kContinue) continue_from_newest();
  if (is_finished_run(s_)) return;  // execute() says so; nothing is touched
  tell(remove_partial_outputs(opt_.output_dir, s_.name));
  tell(claim_run_outputs(
      {opt_.output_dir, s_.name, first_output_index(s_), is_fresh_input(s_), opt_.input, opt_.existing}));
  if (s_.params.fluid.enabled) {
    const std::string w = fluid_stiffness_warning(s_);
    if (!w.empty()) std::cerr << "tillsim: " << w << "\n";
  }
  if (!opt_.quiet)
    std::cerr << "tillsim: " << s_.grains.size() << " grains, dt = " << s_.params.dt << " s, backend "
              << backend_->name() << " (" << backend_->description() << ")\n";
  backend_->upload(s_);
  status_ = std::make_unique<StatusFile>(opt_.output_dir, s_.name, backend_->name());
  snapshots_ = std::make_unique<SnapshotWriter>(*backend_, *status_, opt_, s_);
  watchdog_ = std::make_unique<WatchdogGuard>(*backend_, opt_.output_dir, s_.name, opt_.input);
  log_ = std::make_unique<RunLog>(opt_.output_dir, s_, opt_.log_every < 0 ? default_run_log_every(s_) : opt_.log_every);
}

Run::~Run() = default;

void Run::continue_from_newest() {
  const std::string newest = newest_snapshot(opt_.output_dir, s_.name);
  if (newest.empty()) return;  // nothing to continue: a fresh start from the input
  std::error_code ec;
  if (std::filesystem::equivalent(newest, opt_.input, ec)) return;
  RunOptions from = opt_;
  from.input = newest;
  State s = load_run_input(from);
  if (s.name != s_.name)
    throw InputError(newest + ": meta/name is '" + s.name + "', not '" + s_.name +
                     "': it is not a snapshot of this run; move it away or give this run another --output-dir");
  s_ = std::move(s);
  opt_.input = newest;
  if (!opt_.quiet) std::cerr << "tillsim: continuing " << s_.name << " from " << newest << "\n";
}

RunSummary Run::execute() {
  if (!status_) {  // (the constructor found a finished run)
    const bool at_end = at_end_time(s_);
    sum_.stop_reason = at_end ? "t_end" : "strain rate";
    std::cerr << "tillsim: " << s_.name << " is already finished (" << sum_.stop_reason
              << ") at t = " << double(s_.time.t) << " s: " << opt_.input << "; nothing to do"
              << (at_end ? " (a later --t-end carries it on)" : " (the strain-rate criterion ended it)") << "\n";
    sum_.last_file = opt_.input;
    sum_.already_finished = true;
    return sum_;
  }
  try {
    run_to_end();
  } catch (const std::exception& e) {
    record_failure(e.what());
    throw;
  }
  return sum_;
}

void Run::run_to_end() {
  const double dt = double(s_.params.dt);
  const double file_dt = double(s_.time.file_dt);
  // A fresh run writes its initial state as snapshot 0; a continued run numbers on.
  if (is_fresh_input(s_)) snapshots_->write(s_);
  s_.time.file_index = OutputSchedule::first_file_index(s_.time.file_index, double(s_.time.t), dt, file_dt);
  OutputSchedule schedule(double(s_.time.t), dt, file_dt);

  const auto t0 = RunClock::now();
  const int64_t step0 = s_.time.step;
  StopRules rules(s_, opt_, t0);
  ProgressLine progress(opt_.quiet, opt_.progress_interval_s, t0, step0, s_.stop.enabled != 0);
  sum_.stop_reason = "t_end";
  t_ = double(s_.time.t);
  step_ = s_.time.step;
  log_->write_if_due(*backend_, s_, backend_->status(), t0);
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
  if (snapshots_->last_step() != step_) snapshots_->write(s_);  // never end without the final state on disk
  finish(t0, step0);
}

std::optional<StopRequest> Run::advance_to(double t_next, StopRules& rules, ProgressLine& progress) {
  const double dt = double(s_.params.dt);
  int64_t n = int64_t(std::ceil((t_next - t_) / dt - 1e-6));
  if (n < 1) n = 1;
  while (n > 0) {
    const int64_t k = std::min({n, kChunk, log_->steps_to_next_row(step_)});
    const BackendStatus st = advance_chunk(k);
    n -= k;
    fluid_warnings_.update(st);
    const auto now = RunClock::now();
    if (log_->write_if_due(*backend_, s_, st, now)) progress.set_detail(log_->progress_text());
    // The grain rest test downloads the grains (into the run's state, as a snapshot does), only
    // at a check where the strain rate and the wall have already come to rest.
    const auto grain_rate = [this](double h) {
      backend_->download(s_);
      return grain_rest_rate(s_, h);
    };
    const std::optional<StopRequest> stop = rules.after_chunk(s_, st, now, grain_rate);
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
  const auto now = RunClock::now();
  log_->write_if_due(*backend_, s_, backend_->status(), now, true);
  const double wall = std::chrono::duration<double>(now - t0).count();
  sum_.last_file = snapshots_->last_file();
  sum_.steps = step_ - step0;
  sum_.wall_s = wall;
  sum_.grain_steps_per_s = wall > 0 ? double(sum_.steps) * double(s_.grains.size()) / wall : 0;
  status_->write(s_, sum_.last_file, run_end_state(sum_));
  if (!opt_.quiet) print_run_done(sum_, t_);
}

void Run::record_failure(const std::string& why) const noexcept {
  try {
    status_->write(s_, snapshots_->last_file(), "failed: " + why);
  } catch (...) {
    // the error that ended the run is reported; a status file that cannot be written must not hide it
  }
}

void Run::tell(const std::string& line) const {
  if (!line.empty()) std::cerr << "tillsim: " << line << "\n";
}

}  // namespace tillsim
