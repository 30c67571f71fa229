#include "tillsim/stop_criterion.h"

#include <cmath>

namespace tillsim {

std::optional<double> StrainRateWindow::add(double t, double h) {
  if (!(h > 0)) {  // no packing height (a wall at or below the bottom): no rate, start again
    samples_.clear();
    return std::nullopt;
  }
  samples_.emplace_back(t, std::log(h));
  // Drop the oldest sample while the window without it still spans hold_time.
  while (samples_.size() > 2 && t - samples_[1].first >= hold_) samples_.pop_front();
  const double t0 = samples_.front().first;
  if (samples_.size() < 2 || t - t0 < hold_ || !(t > t0)) return std::nullopt;
  // Least-squares slope, about the window's mean time (well conditioned).
  double tm = 0, ym = 0;
  for (const auto& [ts, ys] : samples_) tm += ts, ym += ys;
  tm /= double(samples_.size()), ym /= double(samples_.size());
  double stt = 0, sty = 0;
  for (const auto& [ts, ys] : samples_) stt += (ts - tm) * (ts - tm), sty += (ts - tm) * (ys - ym);
  return sty / stt;
}

}  // namespace tillsim
