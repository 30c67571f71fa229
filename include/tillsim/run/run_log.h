// The run log OUTPUT_DIR/NAME.log.tsv: one row of bulk numbers every N steps (LIGGGHTS's thermo
// output, sphere's energy plots), for watching a run and plotting it afterwards
// (tillsim.series.read_log, tillsim.plots.run_log). Tab-separated, a header line of column names
// with their units in brackets ("t[s]"), one row per line, appended and flushed row by row so a
// crashed run keeps every row written. The columns are kRunLogColumns (docs/outputs.md).
#pragma once
#include <cstdint>
#include <cstdio>
#include <string>

#include "tillsim/backend.h"
#include "tillsim/grain_sums.h"
#include "tillsim/run/progress.h"
#include "tillsim/state.h"

namespace tillsim {

// One row. Without a top wall its columns are NaN; without the fluid the sweeps and residual are 0.
struct RunLogRow {
  int64_t step = 0;
  double t = 0;                 // simulated time, s
  double ke_translational = 0;  // sum of m |v|^2 / 2 over the grains, J
  double ke_rotational = 0;     // sum of I |w|^2 / 2 (I = 2/5 m r^2), J
  double wall_z = 0;            // top wall position, m
  double wall_vz = 0;           // top wall velocity, m/s
  double wall_force = 0;        // z-force of the grains on the top wall, N
  double wall_stress = 0;       // wall_force / (Lx Ly), Pa
  double porosity = 0;          // 1 - grain volume / box volume below the top wall (or the packing top)
  double coordination = 0;      // grain-grain contacts per grain (walls excluded)
  int32_t fluid_sweeps = 0;     // Jacobi sweeps of the last pressure solve
  double fluid_residual = 0;    // scaled residual of the last pressure solve
  double wall_s_per_step = 0;   // wall-clock s per step since the previous row (NaN on the first row)
};

// The header line (no newline): the column names with units, tab-separated.
std::string run_log_header();
// One row as a line (no newline) in the header's order: t and wall_z with 15 significant digits
// (small changes of large values), the others with 9.
std::string format_run_log_row(const RunLogRow& r);

// The bulk numbers of a downloaded state `s` (grain_sums of it) with the backend status st;
// wall_s_per_step is left for the caller.
RunLogRow measure_run_log_row(const State& s, const BackendStatus& st);
// The same from the sums over the grains (Backend::grain_sums) and the run's parameters p.
RunLogRow measure_run_log_row(const GrainSums& g, const SimParams& p, const BackendStatus& st);

// The steps between rows when none is given: a multiple of the run's 200-step chunks giving at
// most about 500 rows from t = 0 to t_end.
int64_t default_run_log_every(const State& s);

// OUTPUT_DIR/NAME.log.tsv
std::string run_log_path(const std::string& output_dir, const std::string& name);

class RunLog {
 public:
  // For the run of state s (as uploaded) writing a row every `every` steps (0: no log) into
  // output_dir. A fresh run (step 0, file index 0) starts a new file; a continued run keeps the
  // rows of the existing file before its first step, so a row is never written twice. Throws
  // RunError when the file cannot be written.
  RunLog(const std::string& output_dir, const State& s, int64_t every);
  ~RunLog();
  RunLog(const RunLog&) = delete;
  RunLog& operator=(const RunLog&) = delete;

  bool enabled() const { return every_ > 0; }
  // Steps from `step` to the next row's step (a large number when off), so that the run can end
  // a chunk there.
  int64_t steps_to_next_row(int64_t step) const;
  // A row when `step` (the backend's step, status st) is due: the first row, a multiple of
  // `every`, or `force` (the end of the run) unless that step has its row already. The grains'
  // figures are the backend's sums over them (Backend::grain_sums: no grain gathered in one place
  // by a decomposed backend); `s` is the run's state (Backend::grain_sums may download into it).
  // Returns whether it wrote a row.
  bool write_if_due(Backend& backend, State& s, const BackendStatus& st, RunClock::time_point now,
                    bool force = false);
  // The last row written (valid once rows() > 0) and the count of rows this run wrote.
  const RunLogRow& last_row() const { return last_; }
  int64_t rows() const { return rows_; }
  // The last row's few numbers for the progress line ("" before the first row).
  std::string progress_text() const;
  const std::string& path() const { return path_; }

 private:
  void keep_rows_before(int64_t step);
  std::string path_;
  int64_t every_ = 0;
  bool fluid_ = false;  // the run has a fluid grid (the progress text names its sweeps)
  std::FILE* file_ = nullptr;
  RunLogRow last_;
  int64_t rows_ = 0;
  RunClock::time_point last_wall_{};
};

}  // namespace tillsim
