// The consolidation stop criterion (stop/rate, stop/hold_time and the rest tests of
// RestTestOptions): the run stops once the packing no longer compacts AND is at rest.
//
// 1. The mean volumetric strain rate d(ln h)/dt over the last hold_time of simulated time is
//    below stop/rate: the least-squares slope of ln h over the window's samples (not the end-point
//    difference, which is zero whenever the window spans a whole number of oscillations).
// 2. The top wall is still: its instantaneous strain rate |v_z| / h stays below
//    wall_factor * stop/rate at every sample of the window. A least-squares mean alone is blind
//    to an undamped stress-controlled wall that oscillates about a fixed height for ever.
// 3. The grains are still: the rms speed of the free grains over h, sqrt(2 E_kin / M) / h (E_kin
//    translational and rotational), is below grain_factor * stop/rate at the check. It needs the
//    grain arrays, so it is evaluated only when 1 and 2 already hold.
#pragma once
#include <deque>
#include <optional>

namespace tillsim {

struct State;
struct GrainSums;

// The rest tests, in units of stop/rate (typed options of RunOptions; `tillsim run
// --stop-wall-factor`, `--stop-grain-factor`). Defaults 1: at rest means no motion faster than
// the rate that already counts as "no compaction". A large factor relaxes a test.
struct RestTestOptions {
  double wall_factor = 1.0;   // max over the window of |v_z|/h <= wall_factor * stop/rate
  double grain_factor = 1.0;  // sqrt(2 E_kin / M)/h of the free grains <= grain_factor * stop/rate
};

class StrainRateWindow {
 public:
  explicit StrainRateWindow(double hold_time_s) : hold_(hold_time_s > 0 ? hold_time_s : 0) {}
  // Add a sample: the height h (m, > 0) of the packing (top wall above the domain bottom) and the
  // wall's velocity wall_vz (m/s) at time t (s, increasing). Returns the mean volumetric strain
  // rate d(ln h)/dt (1/s, least-squares slope) over the shortest window of past samples that
  // spans at least hold_time (with hold_time 0: the last two samples), or nothing while the
  // samples span less.
  std::optional<double> add(double t, double h, double wall_vz = 0);
  // Start time of the window of the last rate returned, s.
  double window_start() const { return samples_.empty() ? -1 : samples_.front().t; }
  // The largest instantaneous wall strain rate |v_z|/h over the window's samples, 1/s.
  double max_wall_rate() const;

 private:
  struct Sample {
    double t, ln_h, wall_rate;  // s, ln(m), 1/s
  };
  double hold_;
  std::deque<Sample> samples_;
};

// The free grains' (neither FIXED nor DRIVEN) rms speed over the packing height h (m):
// sqrt(2 E_kin / M) / h, 1/s, with E_kin = sum 1/2 (m v^2 + I w^2); 0 without free grains.
double grain_rest_rate(const State& s, double h);
// The same from the sums over the grains (GrainSums: their free_two_e and free_mass).
double grain_rest_rate(const GrainSums& g, double h);

}  // namespace tillsim
