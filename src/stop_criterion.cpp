#include "tillsim/stop_criterion.h"

#include <algorithm>
#include <cmath>

#include "tillsim/grain_sums.h"

namespace tillsim {

std::optional<double> StrainRateWindow::add(double t, double h, double wall_vz) {
  if (!(h > 0)) {  // no packing height (a wall at or below the bottom): no rate, start again
    samples_.clear();
    return std::nullopt;
  }
  samples_.push_back({t, std::log(h), std::fabs(wall_vz) / h});
  // Drop the oldest sample while the window without it still spans hold_time.
  while (samples_.size() > 2 && t - samples_[1].t >= hold_) samples_.pop_front();
  const double t0 = samples_.front().t;
  if (samples_.size() < 2 || t - t0 < hold_ || !(t > t0)) return std::nullopt;
  // Least-squares slope, about the window's mean time (well conditioned).
  double tm = 0, ym = 0;
  for (const Sample& s : samples_) tm += s.t, ym += s.ln_h;
  tm /= double(samples_.size()), ym /= double(samples_.size());
  double stt = 0, sty = 0;
  for (const Sample& s : samples_) stt += (s.t - tm) * (s.t - tm), sty += (s.t - tm) * (s.ln_h - ym);
  return sty / stt;
}

double StrainRateWindow::max_wall_rate() const {
  double m = 0;
  for (const Sample& s : samples_) m = std::max(m, s.wall_rate);
  return m;
}

double grain_rest_rate(const State& s, double h) { return grain_rest_rate(grain_sums(s), h); }

double grain_rest_rate(const GrainSums& g, double h) {
  const double two_e = g.free_two_e.value(), mass = g.free_mass.value();  // 2 E_kin (J), M (kg)
  if (!(mass > 0) || !(h > 0)) return 0;
  return std::sqrt(two_e / mass) / h;
}

}  // namespace tillsim
