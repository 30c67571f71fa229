#include "tillsim/driver.h"

#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "tillsim/backend.h"
#include "tillsim/error.h"
#include "tillsim/fluid.h"
#include "tillsim/contact_load.h"
#include "tillsim/format.h"
#include "tillsim/stop_criterion.h"
#include "tillsim/timestep.h"
#include "tillsim/validate.h"
#include "tillsim/vtk_writer.h"
#include "tillsim/watchdog.h"

namespace tillsim {

namespace {

std::atomic<int> g_signal{0};
extern "C" void on_signal(int sig) { g_signal.store(sig); }

std::string format_duration(double s) {
  if (!std::isfinite(s) || s < 0) return "?";
  const long t = long(s + 0.5);
  std::ostringstream m;
  m << t / 3600 << ':' << std::setw(2) << std::setfill('0') << (t / 60) % 60 << ':' << std::setw(2) << t % 60;
  return m.str();
}

// Written to a temporary name and renamed, so a reader never sees a partial status file.
// `backend`: the one that ran (cpu or cuda), so that `--backend auto` still says which.
void write_status(const std::string& path, const State& s, const std::string& last_file, const std::string& state,
                  const std::string& backend) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream f(tmp);
    const double pct = s.time.t_end > 0 ? 100.0 * double(s.time.t) / double(s.time.t_end) : 100.0;
    f << std::setprecision(10) << "time " << s.time.t << "\nt_end " << s.time.t_end << "\npercent " << pct
      << "\nstep " << s.time.step << "\nlast_file " << last_file << "\nstate " << state << "\nbackend " << backend
      << "\n";
    f.close();  // flushes: a full disk shows here
    if (!f) {
      std::remove(tmp.c_str());
      throw RunError("cannot write status file " + tmp + " (disk full or not writable?)");
    }
  }
  std::filesystem::rename(tmp, path);
}

}  // namespace

std::string snapshot_path(const std::string& output_dir, const std::string& name, int64_t index) {
  char num[32];
  std::snprintf(num, sizeof num, "%05lld", static_cast<long long>(index));
  return (std::filesystem::path(output_dir) / (name + ".output" + num + ".bin")).string();
}

RunSummary run_simulation(const RunOptions& opt) {
  State s = read_state_unvalidated(opt.input);
  if (opt.t_end) s.time.t_end = Real(*opt.t_end);
  if (opt.t_end && s.time.t_end < s.time.t)  // (a file's own t_end is checked by validate_state)
    throw InputError(opt.input + ": --t-end " + std::to_string(double(s.time.t_end)) +
                     " is before the snapshot's time " + std::to_string(double(s.time.t)));
  validate_state(s, opt.input);  // first: a bad radius is named as such, not as a bad automatic dt
  choose_time_step(s, opt.force, opt.input);
  validate_state(s, opt.input);

  if (opt.vtk) require_vtk();  // refuse before running, not at the first snapshot
  std::unique_ptr<Backend> backend = make_backend(opt.backend, opt.backend_options);
  if (s.params.fluid.enabled && !backend->supports_fluid()) {
    // Both backends have one; a future backend without it falls back to the CPU under auto.
    if (opt.backend != "auto")
      throw RunError("the " + backend->name() + " backend has no pore-pressure stage (fluid/enabled = 1): "
                     "use --backend cpu");
    backend = make_backend("cpu", opt.backend_options);
  }
  if (s.params.fluid.enabled) {
    const std::string w = fluid_stiffness_warning(s);
    if (!w.empty()) std::cerr << "tillsim: " << w << "\n";
  }
  if (!opt.quiet) std::cerr << "tillsim: " << s.grains.size() << " grains, dt = " << s.params.dt << " s, backend "
                            << backend->description() << "\n";
  backend->upload(s);
  std::filesystem::create_directories(opt.output_dir);
  const std::string status_path = (std::filesystem::path(opt.output_dir) / (s.name + ".status")).string();

  std::unique_ptr<VtkRunWriter> vtk;
  if (opt.vtk) {
    VtkOptions vo;
    vo.ascii = opt.vtk_ascii;
    const bool continued = !(s.time.step == 0 && s.time.file_index == 0);
    vtk = std::make_unique<VtkRunWriter>(opt.output_dir, s.name, vo, continued, double(s.time.t));
  }

  RunSummary sum;
  auto write_snapshot = [&]() {
    backend->download(s);
    if (s.params.fluid.enabled) s.fluid.grain_load = vertical_contact_load(s);  // eq. 6 (derived)
    const int64_t index = s.time.file_index;
    const std::string path = snapshot_path(opt.output_dir, s.name, index);
    s.time.file_index += 1;  // the file records the index of the next snapshot to write
    write_state(s, path);
    if (vtk) vtk->write(s, index);
    sum.last_file = path;
    write_status(status_path, s, path, "running", backend->name());
  };

  // Watchdog, after every chunk and so before any snapshot: a diverged state is never written as
  // a snapshot (the last good one stays the newest); it goes to NAME.crash.bin for inspection.
  const WatchdogLimits watch_limits;
  auto watchdog = [&](const char* failed_step) {
    const WatchdogReport wr = backend->check(s.params, watch_limits);
    if (wr.ok()) return;
    std::string msg = watchdog_message(wr, s.params);
    if (failed_step) msg += std::string(" (the step failed with: ") + failed_step + ")";
    const std::string crash = (std::filesystem::path(opt.output_dir) / (s.name + ".crash.bin")).string();
    try {
      State bad = s;
      backend->download(bad);
      bad.fluid.grain_load.clear();  // derived from the last good snapshot: not this state's
      write_state(bad, crash);
      msg += "; the diverged state is in " + crash;
    } catch (const std::exception& e) {
      msg += std::string("; (the diverged state could not be written: ") + e.what() + ")";
    }
    msg += "; the last good snapshot is " + (sum.last_file.empty() ? opt.input : sum.last_file);
    try {
      write_status(status_path, s, sum.last_file, "failed (watchdog at step " + std::to_string(wr.step) + ")",
                   backend->name());
    } catch (const std::exception&) {
    }
    throw RunError(msg);
  };

  const double dt = double(s.params.dt);
  const double file_dt = double(s.time.file_dt);
  // A fresh run writes its initial state as snapshot 0; a continued run numbers on from the
  // snapshot's file_index, at least from the index of the first output time after its time (an
  // input written with file_index 0 at t > 0). The numbers only name files; next_k is the schedule.
  if (s.time.step == 0 && s.time.file_index == 0) write_snapshot();
  while (double(s.time.file_index) * file_dt < double(s.time.t) + 0.5 * dt) ++s.time.file_index;
  // Output times are the multiples k * file_dt (s), whatever the file numbers: a snapshot off that
  // grid (a wall-limit or signal stop, an end time between two outputs) takes the next number but
  // must not move the schedule, or the run continued from it would skip one output time. k counts
  // on from the first multiple after the start (not recomputed from t: with file_dt < 1.5 dt an
  // output lands up to a step late, within half a step of the next multiple).
  int64_t next_k = int64_t(std::ceil((double(s.time.t) + 0.5 * dt) / file_dt));

  g_signal.store(0);
  auto old_int = std::signal(SIGINT, on_signal);
  auto old_term = std::signal(SIGTERM, on_signal);

  const auto t0 = std::chrono::steady_clock::now();
  auto last_print = t0;
  const int64_t step0 = s.time.step;
  constexpr int64_t kChunk = 200;  // steps between checks of the stop criterion and the clock
  sum.stop_reason = "t_end";
  double t = double(s.time.t);
  int64_t step = s.time.step;
  int64_t fluid_reported = 0;
  StrainRateWindow strain_window(double(s.stop.hold_time));  // a continued run refills its window
  while (true) {
    const double t_end = double(s.time.t_end);
    const double t_next = std::min(double(next_k) * file_dt, t_end);
    if (t >= t_end - 0.5 * dt) break;
    int64_t n = int64_t(std::ceil((t_next - t) / dt - 1e-6));
    if (n < 1) n = 1;
    bool stop = false;
    while (n > 0 && !stop) {
      const int64_t k = std::min(n, kChunk);
      try {
        backend->advance(k);
      } catch (const RunError& e) {
        watchdog(e.what());  // a diverged state is named by the watchdog (NaN grains overflow contacts)
        throw;
      }
      n -= k;
      const BackendStatus st = backend->status();
      t = double(st.t);
      step = st.step;
      watchdog(nullptr);
      if (st.fluid_unconverged_total > fluid_reported) {  // never silent (the backend stops the run later)
        std::fprintf(stderr,
                     "tillsim: warning: fluid pressure solve did not converge at step %lld (scaled residual %.3g "
                     "after %d sweeps; %lld unconverged fluid steps so far, %d in a row)\n",
                     static_cast<long long>(step), double(st.fluid_residual), st.fluid_iterations,
                     static_cast<long long>(st.fluid_unconverged_total), st.fluid_unconverged_run);
        fluid_reported = st.fluid_unconverged_total;
      }
      if (s.stop.enabled) {
        const std::optional<double> rate = strain_window.add(t, double(st.top.z - s.params.domain.origin.z));
        if (rate && std::fabs(*rate) < double(s.stop.rate)) {
          s.stop.below_since = Real(strain_window.window_start());
          stop = true;
          sum.stop_reason = "strain rate";
        }
      }
      if (g_signal.load()) {
        stop = true;
        sum.stop_reason = "signal";
        sum.signal = g_signal.load();
      }
      const auto now = std::chrono::steady_clock::now();
      // (A chunk that reached t_end finished the run: not a wall-limit stop.)
      if (opt.max_wall_s > 0 && !stop && t < double(s.time.t_end) - 0.5 * dt &&
          std::chrono::duration<double>(now - t0).count() >= opt.max_wall_s) {
        stop = true;  // a batch job's time limit: end with a snapshot to continue from
        sum.stop_reason = "wall limit";
      }
      if (!opt.quiet && std::chrono::duration<double>(now - last_print).count() >= opt.progress_interval_s) {
        last_print = now;
        const double wall = std::chrono::duration<double>(now - t0).count();
        const double sps = double(step - step0) / wall;
        const double eta = (t_end - t) / dt / sps;
        std::fprintf(stderr, "t = %.6g s (%5.1f%%)  %.4g steps/s  ETA %s\n", t, 100.0 * t / t_end, sps,
                     format_duration(eta).c_str());
      }
    }
    const bool at_output = t >= t_next - 0.5 * dt;
    if (at_output || stop) write_snapshot();
    if (t >= double(next_k) * file_dt - 0.5 * dt) ++next_k;
    if (stop) break;
  }
  if (s.time.step != step) write_snapshot();  // never end without the final state on disk

  std::signal(SIGINT, old_int);
  std::signal(SIGTERM, old_term);
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  sum.steps = step - step0;
  sum.wall_s = wall;
  sum.grain_steps_per_s = wall > 0 ? double(sum.steps) * double(s.grains.size()) / wall : 0;
  write_status(status_path, s, sum.last_file, "finished (" + sum.stop_reason + ")", backend->name());
  if (!opt.quiet) {
    std::fprintf(stderr,
                 "tillsim: done (%s) at t = %.6g s: %lld steps in %.3f s wall, %.4g steps/s, %.4g grain-steps/s; "
                 "last file %s\n",
                 sum.stop_reason.c_str(), t, static_cast<long long>(sum.steps), wall, double(sum.steps) / wall,
                 sum.grain_steps_per_s, sum.last_file.c_str());
  }
  return sum;
}

}  // namespace tillsim
