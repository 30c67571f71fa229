#include "tillsim/run/stop_rules.h"

#include <cmath>

#include "tillsim/driver.h"

namespace tillsim {

StopRules::StopRules(const State& s, const RunOptions& opt, std::chrono::steady_clock::time_point t0)
    : dt_(double(s.params.dt)),
      max_wall_s_(opt.max_wall_s),
      stop_signal_(opt.stop_signal),
      t0_(t0),
      strain_window_(double(s.stop.hold_time)),  // a continued run refills its window
      rest_(opt.stop_rest) {}

bool StopRules::consolidated(const State& s, const BackendStatus& st, const GrainRate& grain_rate) {
  const double h = double(st.top.z - s.params.domain.origin.z);
  const std::optional<double> rate = strain_window_.add(double(st.t), h, double(st.top.vz));
  const double limit = double(s.stop.rate);
  if (!rate || !(std::fabs(*rate) < limit)) return false;
  if (!(strain_window_.max_wall_rate() <= rest_.wall_factor * limit)) return false;  // the wall still moves
  return !grain_rate || grain_rate(h) <= rest_.grain_factor * limit;
}

std::optional<StopRequest> StopRules::after_chunk(State& s, const BackendStatus& st,
                                                  std::chrono::steady_clock::time_point now,
                                                  const GrainRate& grain_rate) {
  const double t = double(st.t);
  std::optional<StopRequest> stop;
  if (s.stop.enabled && consolidated(s, st, grain_rate)) {
    s.stop.below_since = strain_window_.window_start();
    stop = StopRequest{"strain rate"};
  }
  const int sig = stop_signal_ ? stop_signal_->load() : 0;
  if (sig) stop = StopRequest{"signal", sig};
  // (A chunk that reached t_end finished the run: not a wall-limit stop.)
  if (max_wall_s_ > 0 && !stop && t < double(s.time.t_end) - 0.5 * dt_ &&
      std::chrono::duration<double>(now - t0_).count() >= max_wall_s_)
    stop = StopRequest{"wall limit"};  // a batch job's time limit: end with a snapshot to continue from
  return stop;
}

}  // namespace tillsim
