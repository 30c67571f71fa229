// The consolidation stop criterion: the mean volumetric strain rate over a window of hold_time, and
// the rest tests (wall and grains still).
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <limits>

#include "run_support.h"
#include "test_support.h"
#include "tillsim/driver.h"
#include "tillsim/format.h"
#include "tillsim/run/stop_rules.h"
#include "tillsim/stop_criterion.h"

namespace tillsim {
namespace {

// A packing compacting at a constant log strain rate: the window mean is that rate once the
// samples span hold_time, and nothing before.
TEST(StopCriterion, MeanRateOfAConstantCompaction) {
  StrainRateWindow w(0.1);
  const double rate = -2e-3;  // 1/s
  for (int k = 0; k <= 30; ++k) {
    const double t = 0.01 * k;
    const auto r = w.add(t, 0.5 * std::exp(rate * t));
    if (t < 0.1 - 1e-12) {
      EXPECT_FALSE(r) << t;
    } else {
      ASSERT_TRUE(r) << t;
      EXPECT_NEAR(*r, rate, 1e-12) << t;
      // The shortest window spanning hold_time (one sample interval more where t - t_1 rounds below it).
      EXPECT_GE(t - w.window_start(), 0.1 - 1e-9) << t;
      EXPECT_LE(t - w.window_start(), 0.11 + 1e-9) << t;
    }
  }
}

// An undamped wall oscillating about a fixed height (23.5 periods per window, any phase): the
// instantaneous rate A w / h ~ 0.7/s, an end-point difference up to 2 A / (h T) = 1e-2/s; the
// least-squares mean stays below 1e-3/s at every check.
TEST(StopCriterion, OscillationAboutAFixedHeightAveragesOut) {
  StrainRateWindow w(0.5);
  const double h0 = 0.4, A = 1e-3, f = 47;  // m, m, Hz
  double worst = 0;
  int n = 0;
  for (int k = 0; k <= 4000; ++k) {
    const double t = 5e-4 * k;
    if (const auto r = w.add(t, h0 + A * std::sin(2 * M_PI * f * t))) worst = std::max(worst, std::fabs(*r)), ++n;
  }
  EXPECT_GT(n, 2000);
  EXPECT_LT(worst, 1e-3);
  // ...while a slow compaction under the same oscillation is seen at every check.
  StrainRateWindow d(0.5);
  double lo = 1, hi = -1;
  for (int k = 0; k <= 4000; ++k) {
    const double t = 5e-4 * k;
    if (const auto r = d.add(t, h0 * std::exp(-0.02 * t) + A * std::sin(2 * M_PI * f * t)))
      lo = std::min(lo, *r), hi = std::max(hi, *r);
  }
  EXPECT_GT(lo, -0.021);
  EXPECT_LT(hi, -0.019);
}

TEST(StopCriterion, ZeroHoldTimeUsesTheLastTwoSamples) {
  StrainRateWindow w(0);
  EXPECT_FALSE(w.add(0, 1.0));
  const auto r = w.add(0.5, 0.5);
  ASSERT_TRUE(r);
  EXPECT_NEAR(*r, std::log(0.5) / 0.5, 1e-15);
  const auto r2 = w.add(1.0, 0.5);
  ASSERT_TRUE(r2);
  EXPECT_EQ(*r2, 0.0);
}

// The rest tests (StopRules): a wall oscillating undamped about a fixed height has a windowed mean
// rate ~0, the old criterion's only test, yet it is not at rest; a settled record is.
BackendStatus wall_sample(double t, double z, double vz) {
  BackendStatus st;
  st.t = Real(t);
  st.top.z = Real(z), st.top.vz = Real(vz);
  return st;
}

State stop_state(double rate, double hold) {
  State s = test::empty_state({0, 0, 0}, test::v3(1, 1, 1), true);
  s.params.dt = Real(1e-4);
  s.time.t_end = Real(100);
  s.stop.enabled = 1;
  s.stop.rate = Real(rate);
  s.stop.hold_time = Real(hold);
  return s;
}

TEST(StopCriterion, AnOscillatingWallRecordDoesNotStopTheRun) {
  State s = stop_state(1e-3, 0.5);
  const auto t0 = std::chrono::steady_clock::now();
  StopRules rules(s, RunOptions{}, t0);
  const double h0 = 0.4, A = 1e-3, w = 2 * M_PI * 47;  // m, m, rad/s: |v_z|/h up to 0.74/s
  for (int k = 0; k <= 4000; ++k) {
    const double t = 5e-4 * k;
    const auto stop = rules.after_chunk(s, wall_sample(t, h0 + A * std::sin(w * t), A * w * std::cos(w * t)), t0);
    ASSERT_FALSE(stop) << "stopped at t = " << t << " with the wall still oscillating";
  }
  EXPECT_EQ(double(s.stop.below_since), -1.0);
}

TEST(StopCriterion, ASettledRecordStopsOnceTheWindowSpansTheHoldTime) {
  State s = stop_state(1e-3, 0.5);
  const auto t0 = std::chrono::steady_clock::now();
  StopRules rules(s, RunOptions{}, t0);
  int asked = 0;
  const auto still = [&asked](double h) {
    EXPECT_NEAR(h, double(Real(0.4)), 1e-12);  // the height the samples carry, 0.4 m as a Real
    ++asked;
    return 1e-6;  // 1/s: grains at rest
  };
  std::optional<StopRequest> stop;
  double t = 0;
  for (int k = 0; k <= 4000 && !stop; ++k) {
    t = 5e-4 * k;
    stop = rules.after_chunk(s, wall_sample(t, 0.4, 1e-6), t0, still);
  }
  ASSERT_TRUE(stop);
  EXPECT_STREQ(stop->reason, "strain rate");
  EXPECT_NEAR(t, 0.5, 1e-9);
  EXPECT_EQ(asked, 1);  // the grains are looked at only once the rate and the wall pass
  EXPECT_NEAR(double(s.stop.below_since), 0.0, 1e-12);
}

TEST(StopCriterion, MovingGrainsOrAWallKickInTheWindowKeepTheRunGoing) {
  // A still wall over fast grains (rms speed / h = 10 x stop/rate): no stop; with the grain test
  // relaxed (--stop-grain-factor 20) it stops.
  State s = stop_state(1e-3, 0.1);
  const auto t0 = std::chrono::steady_clock::now();
  const auto moving = [](double) { return 1e-2; };
  StopRules rules(s, RunOptions{}, t0);
  for (int k = 0; k <= 400; ++k) ASSERT_FALSE(rules.after_chunk(s, wall_sample(1e-3 * k, 0.4, 0), t0, moving)) << k;
  RunOptions relaxed;
  relaxed.stop_rest.grain_factor = 20;
  StopRules lenient(s, relaxed, t0);
  std::optional<StopRequest> stop;
  for (int k = 0; k <= 400 && !stop; ++k) stop = lenient.after_chunk(s, wall_sample(1e-3 * k, 0.4, 0), t0, moving);
  EXPECT_TRUE(stop);
  // One wall kick of |v_z|/h = 2 x stop/rate inside the window holds the stop back until the kick
  // has left the window (hold_time later).
  State s2 = stop_state(1e-3, 0.1);
  StopRules kicked(s2, RunOptions{}, t0);
  double t_stop = -1;
  for (int k = 0; k <= 400 && t_stop < 0; ++k) {
    const double t = 1e-3 * k;
    if (kicked.after_chunk(s2, wall_sample(t, 0.4, k == 50 ? 8e-4 : 0), t0)) t_stop = t;
  }
  EXPECT_NEAR(t_stop, 0.151, 1.5e-3);  // not at 0.1, when the window first spans hold_time
}

TEST(StopCriterion, GrainRestRateIsTheRmsSpeedOfTheFreeGrainsOverH) {
  State s = test::empty_state({0, 0, 0}, test::v3(1, 1, 1), true);
  test::add_grain(s, test::v3(0.2, 0.5, 0.5), Real(0.01), test::v3(3e-3, 0, 0));
  test::add_grain(s, test::v3(0.6, 0.5, 0.5), Real(0.01), test::v3(0, 0, -3e-3));
  test::add_grain(s, test::v3(0.8, 0.5, 0.5), Real(0.01), test::v3(5, 0, 0), kFlagDriven);  // prescribed: left out
  // The speeds and the radius as the grains hold them (3e-3 m/s and 0.01 m rounded to a Real).
  const double v = double(Real(3e-3)), r = double(Real(0.01));
  EXPECT_NEAR(grain_rest_rate(s, 0.5), v / 0.5, 1e-15);
  // spin: 1/2 I w^2 with I = 2/5 m r^2 adds (2/5) r^2 w^2 / 2 per grain to v_rms^2 (two grains).
  // m and I are Reals (grain_mass, grain_inertia: a few roundings each), so I/m carries a few
  // epsilons of Real; 8 of them bound the result (the double tolerance stands where it is larger).
  s.grains.wz[0] = Real(1.0);
  const double spun = std::sqrt(v * v + 0.4 * r * r * 1.0 / 2) / 0.5;
  const double eps = double(std::numeric_limits<Real>::epsilon());
  EXPECT_NEAR(grain_rest_rate(s, 0.5), spun, std::max(1e-15, 8 * eps * spun));
}

// End to end through the driver: a 4 x 4 x 4 simple-cubic column under a stress-controlled top
// wall. Undamped (gamma_n = 0) the wall keeps oscillating at ~75 Hz with an instantaneous strain
// rate ~1/s while the window mean of ln h falls below 5e-3/s: the bed is not at rest, and the run
// goes to t_end. With normal damping the oscillation dies out and the run stops on "strain rate"
// with the wall and the grains still.
State loaded_column(double rate, double hold, double damping_ratio = 0) {
  const double r = 0.01;
  State s = test::empty_state({0, 0, 0}, test::v3(8 * r, 8 * r, 12 * r), true);
  s.params.material.E = Real(1e6);
  s.params.gravity = test::v3(0, 0, -9.81);
  s.params.bottom_wall = 1;
  for (int k = 0; k < 4; ++k)
    for (int j = 0; j < 4; ++j)
      for (int i = 0; i < 4; ++i)
        test::add_grain(s, test::v3((2 * i + 1) * r, (2 * j + 1) * r, (2 * k + 1) * r), Real(r));
  const double m = double(test::mass_of(s, 0));
  const double kn = double(s.params.material.E) * M_PI * r;  // eq. 1, r_i + r_j = 2r
  s.params.material.gamma_n = Real(damping_ratio * 2 * std::sqrt(kn * m));
  s.params.top.mode = int32_t(TopWallMode::kStress);
  s.params.top.z = Real(8 * r);
  s.params.top.mass = Real(16 * m);
  s.params.top.sigma0 = Real(10 * m * 9.81 / (4 * r * r));  // 10 grain weights per column
  s.params.dt = Real(0.07) * test::time_scale(s);
  s.time.t_end = Real(0.6);
  s.time.file_dt = Real(0.2);
  s.stop.enabled = 1;
  s.stop.rate = Real(rate);
  s.stop.hold_time = Real(hold);
  s.name = "column";
  return s;
}

RunSummary run_column(const State& s, const std::string& tag) {
  return run_simulation(test::cpu_run_options(s, test::fresh_dir("stop_" + tag)));
}

TEST(StopCriterion, UndampedOscillatingWallRunsToTheEnd) {
  const RunSummary sum = run_column(loaded_column(5e-3, 0.2), "undamped");
  EXPECT_EQ(sum.stop_reason, "t_end");
  const State last = read_state(sum.last_file);
  EXPECT_NEAR(double(last.time.t), 0.6, 1e-4);
  EXPECT_EQ(double(last.stop.below_since), -1.0);
  // The wall is still oscillating: its instantaneous rate is far above the threshold.
  const double h = double(last.params.top.z);
  std::printf("[stop] undamped: t = %.4f s, wall |vz|/h = %.3g 1/s, grain rms speed/h = %.3g 1/s\n",
              double(last.time.t), std::fabs(double(last.params.top.vz)) / h, grain_rest_rate(last, h));
}

TEST(StopCriterion, DampedColumnStopsAtRest) {
  const RunSummary sum = run_column(loaded_column(5e-3, 0.2, 0.3), "damped");
  EXPECT_EQ(sum.stop_reason, "strain rate");
  const State last = read_state(sum.last_file);
  EXPECT_LT(double(last.time.t), 0.6);
  EXPECT_GE(double(last.time.t), 0.2);  // not before the window spans hold_time
  EXPECT_NEAR(double(last.time.t) - double(last.stop.below_since), 0.2, 0.02);
  const double h = double(last.params.top.z);
  EXPECT_LT(std::fabs(double(last.params.top.vz)) / h, 5e-3);
  EXPECT_LT(grain_rest_rate(last, h), 5e-3);
  std::printf("[stop] damped: stopped at t = %.4f s, wall |vz|/h = %.3g 1/s, grain rms speed/h = %.3g 1/s\n",
              double(last.time.t), std::fabs(double(last.params.top.vz)) / h, grain_rest_rate(last, h));
}

}  // namespace
}  // namespace tillsim
