// The run driver: time loop, output cadence, stop criteria, progress and status.
#pragma once
#include <atomic>
#include <optional>
#include <string>

#include "tillsim/backend_options.h"
#include "tillsim/run/run_outputs.h"
#include "tillsim/state.h"
#include "tillsim/stop_criterion.h"

namespace tillsim {

struct RunOptions {
  std::string input;               // input/NAME.bin or output/NAME.outputNNNNN.bin
  std::string backend = "auto";    // cpu | cuda | auto
  BackendOptions backend_options;  // CUDA device and kernels, host memory limit
  std::string output_dir = "output";
  bool quiet = false;                // no progress lines
  bool name_lines = false;           // the start and progress lines name the run (several runs in one process)
  bool force = false;                // accept a dt above the stability bound
  std::optional<double> t_end;       // override the end time (continuing a run)
  double progress_interval_s = 2.0;  // wall-clock seconds between progress lines
  bool vtk = false;                  // also write VTK frames and .pvd series beside each snapshot
  bool vtk_ascii = false;            // VTK data arrays as ASCII (debugging)
  // Steps between rows of the run log OUTPUT_DIR/NAME.log.tsv (tillsim/run/run_log.h); 0: no log;
  // < 0: default_run_log_every (at most about 500 rows per run).
  int64_t log_every = -1;
  // The consolidation stop (stop/ sections) fires only when the bed is also at rest: the wall's
  // |v_z|/h over the whole window and the free grains' rms speed over h at the check below these
  // factors times stop/rate (stop_criterion.h).
  RestTestOptions stop_rest;
  double max_wall_s = 0;  // > 0: stop with a snapshot once this much wall-clock time has passed
                          // since stepping began (checked every 200 steps)
  // Nonzero: a stop request, e.g. the SIGINT/SIGTERM the program caught (main.cpp installs the
  // handlers); the run ends with a final snapshot and RunSummary::signal set to the value. Read
  // after every chunk of 200 steps; null: no stop requests.
  const std::atomic<int>* stop_signal = nullptr;
  // Snapshots of an earlier run of this name in output_dir that the run would overwrite or leave
  // in its series: refused (the default), continued from the newest (--continue), or removed
  // first (--overwrite). See claim_run_outputs (tillsim/run/run_outputs.h).
  ExistingOutputs existing = ExistingOutputs::kRefuse;
};

// Exit statuses of `tillsim run` (README "Exit status"; 128 + N for a stop by signal N): a bug,
// bad input (file, option, command line), a run that cannot go on (including not enough
// memory), and a run stopped at --max-wall: incomplete, continue it from its last snapshot
// (EX_TEMPFAIL of sysexits.h: "try again later").
constexpr int kExitInternal = 1;
constexpr int kExitBadInput = 2;
constexpr int kExitRunFailed = 3;
constexpr int kExitWallLimit = 75;

struct RunSummary {
  int64_t steps = 0;
  double wall_s = 0;
  double grain_steps_per_s = 0;
  std::string last_file;
  std::string stop_reason;        // "t_end", "strain rate", "signal", "wall limit"
  int signal = 0;                 // SIGINT/SIGTERM that ended the run, 0 if none
  bool already_finished = false;  // the input was the end of a finished run: nothing was done
};

// Runs a simulation to its end; throws InputError (bad input, outputs in the way, another run of
// the name in output_dir) or RunError (run failed; the status file says "failed: ...").
RunSummary run_simulation(const RunOptions& opt);

// output_dir/NAME.outputNNNNN.bin
std::string snapshot_path(const std::string& output_dir, const std::string& name, int64_t index);

}  // namespace tillsim
