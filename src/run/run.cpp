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

Run::Run(const RunOptions& opt) : Run(opt, load_run_input(opt)) {}

Run::Run(const RunOptions& opt, State input) : opt_(opt), s_(std::move(input)) {
  if (opt_.vtk) require_vtk();  // refuse before running, not at the first snapshot
  backend_ = choose_backend(opt_, s_);
  prepare_output_dir(opt_.output_dir, "--output-dir");
  lock_ = std::make_unique<OutputLock>(opt_.output_dir, s_.name);  // before any output is read or written
  tell(lock_->note());
  if (opt_.existing == ExistingOutputs::kContinue) continue_from_newest();
  if (is_finished_run(s_)) return;  // start() says so; nothing is touched
  // The partial files of a killed run are debris, removed (and named) even when the claim is
  // refused; the claim is refused now, before any output of any run is written.
  tell(remove_partial_outputs(opt_.output_dir, s_.name));
  check_run_outputs(claim());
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

OutputClaim Run::claim() const {
  return {opt_.output_dir, s_.name, first_output_index(s_), is_fresh_input(s_), opt_.input, opt_.existing};
}

RunSummary Run::execute() {
  start();
  while (running_) advance_slice();
  return sum_;
}

void Run::start() {
  if (is_finished_run(s_)) {  // (the constructor found a finished run)
    const bool at_end = at_end_time(s_);
    sum_.stop_reason = at_end ? "t_end" : "strain rate";
    std::cerr << "tillsim: " << s_.name << " is already finished (" << sum_.stop_reason
              << ") at t = " << double(s_.time.t) << " s: " << opt_.input << "; nothing to do"
              << (at_end ? " (a later --t-end carries it on)" : " (the strain-rate criterion ended it)") << "\n";
    sum_.last_file = opt_.input;
    sum_.already_finished = true;
    return;
  }
  open_outputs();
  running_ = true;
  recording_failure([this] { begin_stepping(); });
}

void Run::open_outputs() {
  tell(claim_run_outputs(claim()));
  if (s_.params.fluid.enabled) {
    const std::string w = fluid_stiffness_warning(s_);
    if (!w.empty()) std::cerr << "tillsim: " << w << "\n";
  }
  backend_->upload_from_file(s_, opt_.input);  // (s_ is opt_.input as read: the constructors)
  // After the upload: a decomposed backend names the rank grid it chose for this state.
  if (!opt_.quiet)
    std::cerr << "tillsim: " << (opt_.name_lines ? s_.name + ": " : "") << s_.grains.size()
              << " grains, dt = " << s_.params.dt << " s, backend " << backend_->name() << " ("
              << backend_->description() << ")\n";
  status_ = std::make_unique<StatusFile>(opt_.output_dir, s_.name, backend_->name());
  snapshots_ = std::make_unique<SnapshotWriter>(*backend_, *status_, opt_, s_);
  watchdog_ = std::make_unique<WatchdogGuard>(*backend_, opt_.output_dir, s_.name, opt_.input);
  log_ = std::make_unique<RunLog>(opt_.output_dir, s_, opt_.log_every < 0 ? default_run_log_every(s_) : opt_.log_every);
}

void Run::begin_stepping() {
  const double dt = double(s_.params.dt);
  const double file_dt = double(s_.time.file_dt);
  // A fresh run writes its initial state as snapshot 0; a continued run numbers on.
  if (is_fresh_input(s_)) snapshots_->write(s_);
  s_.time.file_index = OutputSchedule::first_file_index(s_.time.file_index, double(s_.time.t), dt, file_dt);
  schedule_.emplace(double(s_.time.t), dt, file_dt);

  t0_ = RunClock::now();
  step0_ = s_.time.step;
  rules_.emplace(s_, opt_, t0_);
  progress_.emplace(opt_.quiet, opt_.progress_interval_s, t0_, step0_, s_.stop.enabled != 0,
                    opt_.name_lines ? s_.name : std::string());
  sum_.stop_reason = "t_end";
  t_ = double(s_.time.t);
  step_ = s_.time.step;
  log_->write_if_due(*backend_, s_, backend_->status(), t0_);
  if (rules_->at_end(t_, double(s_.time.t_end))) finish();
}

void Run::advance_slice() {
  const int64_t k = begin_chunk();
  advance_backend(k);
  end_chunk();
}

int64_t Run::begin_chunk() {
  if (stretch_left_ == 0) {  // a new stretch: to the next output time or t_end
    t_next_ = schedule_->next_stop(double(s_.time.t_end));
    stretch_left_ = std::max<int64_t>(1, int64_t(std::ceil((t_next_ - t_) / double(s_.params.dt) - 1e-6)));
  }
  chunk_ = std::min({stretch_left_, kChunk, log_->steps_to_next_row(step_)});
  return chunk_;
}

void Run::advance_backend(int64_t k) {
  recording_failure([this, k] {
    try {
      backend_->advance(k);
    } catch (const RunError& e) {
      // a diverged state is named by the watchdog (NaN grains overflow contacts)
      watchdog_->check(s_, snapshots_->last_file(), e.what());
      throw;
    }
  });
}

void Run::end_chunk() {
  recording_failure([this] {
    const BackendStatus st = backend_->status();
    t_ = double(st.t);
    step_ = st.step;
    watchdog_->check(s_, snapshots_->last_file());
    stretch_left_ -= chunk_;
    fluid_warnings_.update(st);
    const auto now = RunClock::now();
    if (log_->write_if_due(*backend_, s_, st, now)) progress_->set_detail(log_->progress_text());
    // The grain rest test sums over the grains (where they are: no download), only at a check
    // where the strain rate and the wall have already come to rest.
    const auto grain_rate = [this](double h) { return grain_rest_rate(backend_->grain_sums(s_), h); };
    const std::optional<StopRequest> stop = rules_->after_chunk(s_, st, now, grain_rate);
    progress_->update(now, t_, double(s_.time.t_end), double(s_.params.dt), step_);
    if (stop || stretch_left_ == 0) end_stretch(stop);
  });
}

void Run::end_stretch(const std::optional<StopRequest>& stop) {
  if (schedule_->reached(t_, t_next_) || stop) snapshots_->write(s_);
  schedule_->advance(t_);
  stretch_left_ = 0;
  if (stop) {
    sum_.stop_reason = stop->reason;
    sum_.signal = stop->signal;
    finish();
  } else if (rules_->at_end(t_, double(s_.time.t_end))) {
    finish();
  }
}

void Run::finish() {
  if (snapshots_->last_step() != step_) snapshots_->write(s_);  // never end without the final state on disk
  const auto now = RunClock::now();
  log_->write_if_due(*backend_, s_, backend_->status(), now, true);
  const double wall = std::chrono::duration<double>(now - t0_).count();
  sum_.last_file = snapshots_->last_file();
  sum_.steps = step_ - step0_;
  sum_.wall_s = wall;
  sum_.grain_steps_per_s = wall > 0 ? double(sum_.steps) * double(s_.grains.size()) / wall : 0;
  status_->write(s_, sum_.last_file, run_end_state(sum_));
  running_ = false;
  if (!opt_.quiet) print_run_done(sum_, t_);
}

template <class F>
void Run::recording_failure(F&& f) {
  try {
    f();
  } catch (const std::exception& e) {
    running_ = false;
    record_failure(e.what());
    throw;
  }
}

void Run::record_failure(const std::string& why) noexcept {
  if (!status_ || !snapshots_) return;  // (no status file yet: the error alone reports it)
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
