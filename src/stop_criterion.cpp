#include "tillsim/stop_criterion.h"

#include <algorithm>
#include <cmath>

#include "tillsim/physics/integrator.h"
#include "tillsim/state.h"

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

double grain_rest_rate(const State& s, double h) {
  const GrainArrays& g = s.grains;
  const Real rho = s.params.material.rho_s;
  const auto at = [](const std::vector<Real>& a, size_t i) { return i < a.size() ? double(a[i]) : 0.0; };
  double two_e = 0, mass = 0;  // 2 E_kin (J), M (kg)
  for (size_t i = 0; i < g.size(); ++i) {
    if (i < g.flags.size() && g.flags[i] != 0) continue;  // FIXED or DRIVEN: prescribed motion
    const double m = double(grain_mass(g.radius[i], rho)), I = double(grain_inertia(g.radius[i], rho));
    const double v2 = at(g.vx, i) * at(g.vx, i) + at(g.vy, i) * at(g.vy, i) + at(g.vz, i) * at(g.vz, i);
    const double w2 = at(g.wx, i) * at(g.wx, i) + at(g.wy, i) * at(g.wy, i) + at(g.wz, i) * at(g.wz, i);
    two_e += m * v2 + I * w2;
    mass += m;
  }
  if (!(mass > 0) || !(h > 0)) return 0;
  return std::sqrt(two_e / mass) / h;
}

}  // namespace tillsim
