// How well the run's clock keeps time. The clock is t += dt in double in every build (the CPU
// backend's clock and the CUDA device clock alike: physics/clock.h), so each step moves it by dt
// rounded to the spacing u of doubles near t. Within one binary octave [2^e, 2^(e+1)) every step
// from a clock value there moves it by the multiple of u nearest dt: the same relative error
// |round(dt/u) u - dt| / dt at every step, a drift of the clock against step * dt (a step into the
// next octave rounds by up to u/2 once: an offset, not a drift). This header computes that error
// exactly for a clock of type T (double for the run's; float for what a float clock would do), so
// that the validation refuses a step by what the clock will do, not by a bound on the spacing alone.
#pragma once
#include <algorithm>
#include <cmath>
#include <limits>

namespace tillsim {

// The largest relative clock error a step may have: a run's times (snapshots, t_end, the
// time-dependent boundary values) within 1/16 of step * dt.
constexpr double kMaxClockStepError = 1.0 / 16.0;

// The largest relative error |step taken - dt| / dt of the steps t += dt of a clock of type T
// whose values run from t0 to t1 + dt / 2 (s) (a run ends within half a step of t_end): the steady
// error of each octave in that range, computed from the spacing of T there. +infinity when a
// step can leave the clock where it was (dt at most half a spacing). 0 for t1 <= t0 (no step).
// Needs t0 >= 0 (validate_state checks time/t first).
template <class T>
double clock_step_error(T t0, T t1, T dt) {
  if (!(dt > T(0))) return std::numeric_limits<double>::infinity();
  if (!(t1 > t0)) return 0.0;
  const T hi = t1 + dt / T(2), lo = t0;
  // The spacing of T in the octave of hi, then each octave below it down to the one holding lo.
  T u = std::nextafter(hi, std::numeric_limits<T>::infinity()) - hi;
  const T octave_base = std::ldexp(T(1), std::numeric_limits<T>::digits - 1);  // (octave start) / u
  double worst = 0;
  while (true) {
    const double rho = double(dt) / double(u);  // steps of dt in spacings (exact: a power-of-2 division)
    if (!(rho > 0.5)) return std::numeric_limits<double>::infinity();
    worst = std::max(worst, std::fabs(rho - std::nearbyint(rho)) / rho);
    // Lower octaves have half the spacing: an error at most 0.5 / (2 rho) there.
    if (0.5 / (2 * rho) <= worst || u * octave_base <= lo || u <= std::numeric_limits<T>::denorm_min()) break;
    u /= T(2);
  }
  return worst;
}

}  // namespace tillsim
