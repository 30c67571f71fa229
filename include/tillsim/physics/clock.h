// The simulation clock: the time t (s) is a double in every build, while the grains' state is
// Real (float in a -DTILLSIM_PRECISION=float build). A float clock t += dt rounds every step to
// the float spacing near t: at t = 1 s a step of 1e-6 s is taken as 9.5e-7 s (4.6 % short, a
// drift of the clock against step * dt), and a step below half a spacing leaves the clock where it
// was. Both backends advance the clock and take the phases of the time-dependent drives (the top
// wall's stress, the top pore pressure) from it with these functions, so that they agree bit for
// bit; in the double build they are the operations of a Real clock, bit for bit.
#pragma once
#include "tillsim/real.h"

namespace tillsim {

// pi in the clock's type (the same value as kPi in the double build).
constexpr double kClockPi = 3.14159265358979323846;

// The clock after one step dt (s): t + dt in double, dt being the Real step of the grains.
TILLSIM_HD inline double clock_step(double t, Real dt) { return t + double(dt); }

// mean + amp sin(2 pi f t) of a drive of frequency f (Hz) at time t (s): the phase and the sum in
// double, rounded once to Real.
TILLSIM_HD inline Real clock_sinusoid(Real mean, Real amp, Real f, double t) {
  return Real(double(mean) + double(amp) * sin(2.0 * kClockPi * double(f) * t));
}

}  // namespace tillsim
