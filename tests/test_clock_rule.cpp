// clock_step_error: the relative error of the clock's steps t += dt, exactly as a clock of float or
// of double takes them (whichever Real is, the rule is checked for both types here).
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "test_support.h"
#include "tillsim/clock_rule.h"
#include "tillsim/error.h"
#include "tillsim/validate.h"

namespace tillsim {
namespace {

// The clock itself: t += dt in T from t0 until t1 - dt / 2 (the run's end), the largest relative
// error of the steps that stay within one octave (the steady rounding; the step into a new
// octave is a one-off offset). +inf when a step leaves the clock where it was.
template <class T>
double stepped_error(T t0, T t1, T dt) {
  double worst = 0;
  for (T t = t0; t < t1 - dt / T(2);) {
    const T next = t + dt;
    if (!(next > t)) return std::numeric_limits<double>::infinity();
    int e0 = 0, e1 = 0;
    (void)std::frexp(t, &e0);
    (void)std::frexp(next, &e1);
    if (e0 == e1 && t > T(0)) worst = std::max(worst, std::fabs(double(next - t) - double(dt)) / double(dt));
    t = next;
  }
  return worst;
}

template <class T>
void expect_exact(T t0, T t1, T dt) {
  SCOPED_TRACE(testing::Message() << (sizeof(T) == 4 ? "float" : "double") << " t0 " << t0 << " t1 " << t1 << " dt "
                                  << dt);
  EXPECT_EQ(clock_step_error<T>(t0, t1, dt), stepped_error<T>(t0, t1, dt));
}

TEST(ClockRule, EqualsTheErrorOfTheClockStepByStep) {
  // Float near 1 s (spacings 6e-8 and 1.2e-7 s): steps of 0.3 to 40 spacings, ties included.
  for (float dt : {2e-8f, 5e-8f, 1e-7f, 2.5e-7f, 5e-7f, 9e-7f, 1e-6f, 4.5f * 1.1920929e-7f, 5e-6f})
    expect_exact<float>(0.9f, 1.02f, dt);
  expect_exact<float>(0.25f, 0.26f, 3e-8f);
  // Double near 2^40 s (spacings 1.2e-4 and 2.4e-4 s).
  const double t = std::ldexp(1.0, 40);
  for (double dt : {5e-5, 1e-4, 1.22e-4, 2.44140625e-4 * 3, 1e-3, 1e-2}) expect_exact<double>(t - 2.0, t + 3.0, dt);
}

TEST(ClockRule, AFloatClockNearOneSecond) {
  // The old rule (8 spacings at t_end) refused any dt below 9.5e-7 s at t_end = 1 s in float.
  EXPECT_LE(clock_step_error<float>(0, 1, 5e-7f), kMaxClockStepError);              // 8.39 spacings below 1 s: 4.6 %
  EXPECT_LE(clock_step_error<float>(0, 1, 4 * 5.9604645e-8f), kMaxClockStepError);  // exactly 4 spacings: 0
  EXPECT_GT(clock_step_error<float>(0, 1, 1e-7f), kMaxClockStepError);              // 1.68 spacings: 19 %
  EXPECT_EQ(clock_step_error<float>(0, 1, 2e-8f), std::numeric_limits<double>::infinity());  // stops
  EXPECT_LT(clock_step_error<double>(0, 1, 1e-9), 1e-6);                                     // the same run in double
  EXPECT_EQ(clock_step_error<float>(1, 1, 1e-12f), 0.0);                                     // at t_end: no step
}

// One grain in a closed 0.1 m box, 10 steps and one snapshot into the run: the clock's cases.
State one_grain_at_step_10() {
  State s = test::empty_state({0, 0, 0}, test::v3(0.1, 0.1, 0.1), false);
  s.name = "clock";
  test::add_grain(s, test::v3(0.05, 0.05, 0.05), Real(0.01));
  s.time.step = 10;
  s.time.file_index = 1;
  return s;
}

// validate_state applies the rule in the type of the clock: double in every build.
TEST(ClockRule, ValidationRefusesByWhatTheClockDoes) {
  State s = one_grain_at_step_10();
  // A clock near 2^33 s (spacing u = 2^-19 s = 1.9e-6 s) with a step of exactly 4 u: no error,
  // though under 8 spacings.
  const double big = std::ldexp(1.0, 33);
  const double u = std::nextafter(big, 2 * big) - big;
  s.time.t = big;
  s.time.t_end = big + 1000 * u;
  s.time.file_dt = 100 * u;
  s.params.dt = Real(4) * u;
  EXPECT_NO_THROW(validate_state(s, "clock.bin"));
  s.params.dt = Real(1.5) * u;  // alternately 1 and 2 spacings: 33 %
  try {
    validate_state(s, "clock.bin");
    ADD_FAILURE() << "accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("time/t"), std::string::npos) << e.what();
  }
}

// Steps a float clock could not carry near 1 s (1.68 spacings of float there, taken as 2: 19 %;
// 0.34 spacings: the float clock stops) are whole steps of the double clock, in every build.
TEST(ClockRule, ValidationAcceptsWhatTheDoubleClockCarries) {
  State s = one_grain_at_step_10();
  s.time.t = 1;
  s.time.t_end = 1.5;
  s.time.file_dt = 0.1;
  for (Real dt : {Real(1e-7), Real(2e-8)}) {
    s.params.dt = dt;
    EXPECT_NO_THROW(validate_state(s, "clock.bin")) << "dt " << dt;
  }
}

}  // namespace
}  // namespace tillsim
