#include "tillsim/run/run_log.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <sstream>

#include "tillsim/atomic_file.h"
#include "tillsim/error.h"
#include "tillsim/packing_column.h"

namespace tillsim {

namespace {

constexpr int64_t kChunkSteps = 200;     // the run's chunk (src/run/run.cpp): default rows fall on chunk ends
constexpr int64_t kDefaultMaxRows = 500;  // rows of a whole run with the default cadence
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// name[unit], in the order of format_run_log_row.
constexpr const char* kColumns[] = {
    "step[-]",        "t[s]",           "ke_trans[J]",    "ke_rot[J]",        "wall_z[m]",
    "wall_vz[m/s]",   "wall_force[N]",  "wall_stress[Pa]", "porosity[-]",     "coordination[-]",
    "fluid_sweeps[-]", "fluid_residual[-]", "wall_s_per_step[s]"};

// The step of a row line (its first field); -1 when it is not a number.
int64_t row_step(const std::string& line) {
  try {
    size_t used = 0;
    const long long v = std::stoll(line, &used);
    return used > 0 ? int64_t(v) : -1;
  } catch (const std::exception&) {
    return -1;
  }
}

}  // namespace

std::string run_log_header() {
  std::string h;
  for (const char* c : kColumns) h += (h.empty() ? "" : "\t") + std::string(c);
  return h;
}

std::string format_run_log_row(const RunLogRow& r) {
  char buf[512];
  std::snprintf(buf, sizeof buf, "%lld\t%.15g\t%.9g\t%.9g\t%.15g\t%.9g\t%.9g\t%.9g\t%.9g\t%.9g\t%d\t%.9g\t%.9g",
                static_cast<long long>(r.step), r.t, r.ke_translational, r.ke_rotational, r.wall_z, r.wall_vz,
                r.wall_force, r.wall_stress, r.porosity, r.coordination, r.fluid_sweeps, r.fluid_residual,
                r.wall_s_per_step);
  return buf;
}

RunLogRow measure_run_log_row(const State& s, const BackendStatus& st) {
  return measure_run_log_row(grain_sums(s), s.params, st);
}

RunLogRow measure_run_log_row(const GrainSums& g, const SimParams& p, const BackendStatus& st) {
  RunLogRow r;
  r.step = st.step;
  r.t = double(st.t);
  r.ke_translational = g.ke_translational.value();
  r.ke_rotational = g.ke_rotational.value();
  const Domain& d = p.domain;
  const double area = double(d.length.x) * double(d.length.y);
  const bool wall = st.top.mode != int32_t(TopWallMode::kNone);
  r.wall_z = wall ? double(st.top.z) : kNaN;
  r.wall_vz = wall ? double(st.top.vz) : kNaN;
  r.wall_force = wall ? double(st.top.force) : kNaN;
  r.wall_stress = wall ? double(st.top.force) / area : kNaN;
  r.porosity = packing_column(g.volume.value(), g.highest, d, st.top).porosity();
  r.coordination = g.grains > 0 ? double(g.contacts) / double(g.grains) : 0.0;
  if (p.fluid.enabled) {
    r.fluid_sweeps = st.fluid_iterations;
    r.fluid_residual = double(st.fluid_residual);
  }
  return r;
}

int64_t default_run_log_every(const State& s) {
  const double dt = double(s.params.dt);
  const double steps = dt > 0 ? std::ceil(double(s.time.t_end) / dt) : 0.0;
  const double chunks = std::ceil(steps / double(kChunkSteps * kDefaultMaxRows));
  return kChunkSteps * std::max<int64_t>(1, std::isfinite(chunks) ? int64_t(chunks) : 1);
}

std::string run_log_path(const std::string& output_dir, const std::string& name) {
  return (std::filesystem::path(output_dir) / (name + ".log.tsv")).string();
}

RunLog::RunLog(const std::string& output_dir, const State& s, int64_t every)
    : path_(run_log_path(output_dir, s.name)), every_(std::max<int64_t>(0, every)) {
  if (!enabled()) return;
  fluid_ = s.params.fluid.enabled != 0;
  const bool continued = !(s.time.step == 0 && s.time.file_index == 0);
  std::error_code ec;
  if (continued && std::filesystem::exists(path_, ec)) keep_rows_before(s.time.step);
  const bool fresh = !std::filesystem::exists(path_, ec) || !continued;
  file_ = std::fopen(path_.c_str(), fresh ? "w" : "a");
  if (!file_) throw RunError("cannot write the run log " + path_ + " (folder missing or not writable?)");
  if (fresh && (std::fprintf(file_, "%s\n", run_log_header().c_str()) < 0 || std::fflush(file_) != 0))
    throw RunError("cannot write the run log " + path_ + " (disk full?)");
}

RunLog::~RunLog() {
  if (file_) std::fclose(file_);
}

// Rewrites the log with its rows before `step` (those of the run being continued; later rows
// belong to a run that went on from a later state and are replaced). A log with other columns
// (an older program) is moved aside to PATH.old.
void RunLog::keep_rows_before(int64_t step) {
  std::ifstream in(path_);
  std::string header, line;
  std::getline(in, header);
  if (header != run_log_header()) {
    in.close();
    std::filesystem::rename(path_, path_ + ".old");
    std::cerr << "tillsim: " << path_ << " has other columns than this program writes: moved to " << path_
              << ".old, starting a new log\n";
    return;
  }
  std::ostringstream kept;
  kept << header << '\n';
  while (std::getline(in, line)) {
    const int64_t k = row_step(line);
    if (k >= 0 && k < step) kept << line << '\n';
  }
  in.close();
  write_file_atomically(path_, kept.str());
}

int64_t RunLog::steps_to_next_row(int64_t step) const {
  if (!enabled()) return std::numeric_limits<int64_t>::max();
  return every_ - step % every_;
}

bool RunLog::write_if_due(Backend& backend, State& s, const BackendStatus& st, RunClock::time_point now,
                          bool force) {
  if (!enabled()) return false;
  const bool written = rows_ > 0 && last_.step == st.step;
  if (written || !(rows_ == 0 || st.step % every_ == 0 || force)) return false;
  const GrainSums sums = backend.grain_sums(s);  // (first: it may download into s)
  RunLogRow r = measure_run_log_row(sums, s.params, st);
  r.wall_s_per_step = rows_ > 0 && r.step > last_.step
                          ? std::chrono::duration<double>(now - last_wall_).count() / double(r.step - last_.step)
                          : kNaN;
  const std::string line = format_run_log_row(r) + "\n";
  if (std::fputs(line.c_str(), file_) < 0 || std::fflush(file_) != 0)
    throw RunError("cannot write the run log " + path_ + " (disk full?)");
  last_ = r;
  last_wall_ = now;
  ++rows_;
  return true;
}

std::string RunLog::progress_text() const {
  if (rows_ == 0) return "";
  char buf[256];
  std::snprintf(buf, sizeof buf, "KE %.3g J  porosity %.4f  Z %.2f", last_.ke_translational + last_.ke_rotational,
                last_.porosity, last_.coordination);
  std::string s = buf;
  if (std::isfinite(last_.wall_z)) {
    std::snprintf(buf, sizeof buf, "  wall z %.6g m  %.4g Pa", last_.wall_z, last_.wall_stress);
    s += buf;
  }
  if (fluid_) {
    std::snprintf(buf, sizeof buf, "  sweeps %d", last_.fluid_sweeps);
    s += buf;
  }
  return s;
}

}  // namespace tillsim
