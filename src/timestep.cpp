#include "tillsim/timestep.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "tillsim/error.h"
#include "tillsim/physics/contact_law.h"
#include "tillsim/physics/integrator.h"

namespace tillsim {

Real critical_time_step(const State& s) {
  const auto& r = s.grains.radius;
  if (r.empty()) return Real(0);
  const auto [rmin, rmax] = std::minmax_element(r.begin(), r.end());
  const Real m_min = grain_mass(*rmin, s.params.material.rho_s);
  const Real k_max = contact_stiffness(s.params.material.E, *rmax, *rmax);
  return std::sqrt(m_min / k_max);
}

Real max_stable_time_step(const State& s) { return Real(0.2) * critical_time_step(s); }

void choose_time_step(State& s, bool force, const std::string& where) {
  const Real tc = critical_time_step(s);
  if (s.grains.size() == 0) {
    if (s.params.dt <= 0) s.params.dt = s.time.file_dt > 0 ? s.time.file_dt / 100 : Real(1e-3);
    return;
  }
  if (s.params.dt == Real(0)) {
    if (s.time.dt_eps > Real(0.2) && !force) {
      std::ostringstream m;
      m << where << ": section 'time/dt_eps': dt_eps = " << s.time.dt_eps
        << " makes the automatic step dt_eps*sqrt(m_min/k_max) larger than the stability bound "
           "0.2*sqrt(m_min/k_max); use dt_eps <= 0.2 (0.07 is usual), or --force";
      throw InputError(m.str());
    }
    s.params.dt = s.time.dt_eps * tc;
    return;
  }
  if (s.params.dt > Real(0.2) * tc && !force) {
    std::ostringstream m;
    m << where << ": section 'params/dt': dt = " << s.params.dt
      << " s is above the stability bound 0.2*sqrt(m_min/k_max) = " << Real(0.2) * tc
      << " s; use a smaller dt, 0 for the automatic step (" << s.time.dt_eps * tc << " s), or --force";
    throw InputError(m.str());
  }
}

}  // namespace tillsim
