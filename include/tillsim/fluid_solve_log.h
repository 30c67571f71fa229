// What a backend remembers of its fluid solves: the counts BackendStatus reports and the stop
// after fluid/max_unconverged consecutive unconverged fluid steps. One copy for both backends.
#pragma once
#include <cstdint>

#include "tillsim/backend.h"
#include "tillsim/fluid_params.h"

namespace tillsim {

struct FluidSolveLog {
  int64_t steps = 0;              // fluid steps since upload
  int64_t unconverged_total = 0;  // of those, not converged
  int32_t unconverged_run = 0;    // consecutive unconverged fluid steps now (continues from the file)
  int32_t iterations = 0;         // sweeps of the last solve
  Real residual = 0;              // scaled residual of the last solve
  Real round_off_floor = 0;       // of the solver (FluidNumbers::round_off_floor; 0: not known)

  // After an upload: no steps yet; the run of unconverged steps continues from the file's count;
  // the solver's round-off floor, which the stop's message names when the tolerance is below it.
  void reset(int32_t unconverged_from_file, Real floor = 0);
  // The outcome of one fluid step at `step`; throws RunError (fluid_unconverged_message) when it
  // makes fp.max_unconverged consecutive unconverged steps.
  void record(bool converged, int32_t sweeps, Real scaled_residual, int64_t step, const FluidParams& fp);
  void fill(BackendStatus& st) const;
};

}  // namespace tillsim
