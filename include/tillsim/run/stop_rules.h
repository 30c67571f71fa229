// When a run stops before its next output: the end time, the consolidation criterion (strain
// rate over a window), a signal (a stop request from the program) and the wall-clock limit.
#pragma once
#include <atomic>
#include <chrono>
#include <functional>
#include <optional>

#include "tillsim/backend.h"
#include "tillsim/state.h"
#include "tillsim/stop_criterion.h"

namespace tillsim {

struct RunOptions;

struct StopRequest {
  const char* reason;  // "strain rate", "signal", "wall limit" (RunSummary::stop_reason)
  int signal = 0;      // the signal that asked for it, 0 if none
};

class StopRules {
 public:
  // For the run of state s (its step dt and stop criterion); stepping began at wall-clock t0.
  StopRules(const State& s, const RunOptions& opt, std::chrono::steady_clock::time_point t0);
  // Whether time t (s) is at the end time t_end (s), within half a step.
  bool at_end(double t, double t_end) const { return t >= t_end - 0.5 * dt_; }
  // After a chunk ending in status st at time `now`: the rule that stops the run there, if any
  // (a signal overrides the strain rate; the wall limit applies only when nothing else stopped
  // it and the chunk did not reach t_end). Sets s.stop.below_since when the strain rate stops it.
  // grain_rate: the free grains' rms speed over h (1/s, grain_rest_rate), asked for only when the
  // mean strain rate and the wall are already at rest (it sums over the grains,
  // Backend::grain_sums); none: the grain test is not made.
  using GrainRate = std::function<double(double h)>;
  std::optional<StopRequest> after_chunk(State& s, const BackendStatus& st, std::chrono::steady_clock::time_point now,
                                         const GrainRate& grain_rate = {});

 private:
  double dt_;                            // s
  double max_wall_s_;                    // > 0: the wall-clock limit, s
  const std::atomic<int>* stop_signal_;  // nonzero: a signal asked the run to stop
  std::chrono::steady_clock::time_point t0_;
  StrainRateWindow strain_window_;
  RestTestOptions rest_;
  // Whether the packing no longer compacts and is at rest (stop_criterion.h) after the sample at t.
  bool consolidated(const State& s, const BackendStatus& st, const GrainRate& grain_rate);
};

}  // namespace tillsim
