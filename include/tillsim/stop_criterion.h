// The consolidation stop criterion (stop/rate, stop/hold_time): the run stops once the mean
// volumetric strain rate of the packing over the last hold_time of simulated time is below
// stop/rate. A mean over a window, not the instantaneous wall velocity: a stress-controlled top
// wall without damping oscillates about its equilibrium for a long time, and its instantaneous
// rate keeps crossing any small threshold although the packing no longer compacts. The mean is
// the least-squares slope of ln h over the window's samples (not the end-point difference, which
// is zero whenever the window spans a whole number of oscillations, whatever the compaction).
#pragma once
#include <deque>
#include <optional>
#include <utility>

namespace tillsim {

class StrainRateWindow {
 public:
  explicit StrainRateWindow(double hold_time_s) : hold_(hold_time_s > 0 ? hold_time_s : 0) {}
  // Add a sample: the height h (m, > 0) of the packing (top wall above the domain bottom) at time
  // t (s, increasing). Returns the mean volumetric strain rate d(ln h)/dt (1/s, least-squares
  // slope) over the shortest window of past samples that spans at least hold_time (with
  // hold_time 0: the last two samples), or nothing while the samples span less.
  std::optional<double> add(double t, double h);
  // Start time of the window of the last rate returned, s.
  double window_start() const { return samples_.empty() ? -1 : samples_.front().first; }

 private:
  double hold_;
  std::deque<std::pair<double, double>> samples_;  // (t, ln h)
};

}  // namespace tillsim
