// The consolidation stop criterion: the mean volumetric strain rate over a window of hold_time.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "run_support.h"
#include "test_support.h"
#include "tillsim/driver.h"
#include "tillsim/format.h"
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

// End to end through the driver: a 4 x 4 x 4 simple-cubic column under an undamped
// stress-controlled top wall (no damping anywhere: the wall keeps oscillating at ~75 Hz with an
// instantaneous strain rate ~1/s). The window mean falls below 5e-3/s once the window fills, so
// the run stops on "strain rate" and writes its last snapshot there; with a threshold of 1e-9/s
// it runs to t_end.
State loaded_column(double rate, double hold) {
  const double r = 0.01;
  State s = test::empty_state({0, 0, 0}, test::v3(8 * r, 8 * r, 12 * r), true);
  s.params.material.E = Real(1e6);
  s.params.material.gamma_n = 0;
  s.params.gravity = test::v3(0, 0, -9.81);
  s.params.bottom_wall = 1;
  for (int k = 0; k < 4; ++k)
    for (int j = 0; j < 4; ++j)
      for (int i = 0; i < 4; ++i)
        test::add_grain(s, test::v3((2 * i + 1) * r, (2 * j + 1) * r, (2 * k + 1) * r), Real(r));
  const double m = double(test::mass_of(s, 0));
  s.params.top.mode = int32_t(TopWallMode::kStress);
  s.params.top.z = Real(8 * r);
  s.params.top.mass = Real(16 * m);
  s.params.top.sigma0 = Real(10 * m * 9.81 / (4 * r * r));  // 10 grain weights per column
  s.params.dt = Real(0.07) * test::time_scale(s);
  s.time.t_end = Real(1.5);
  s.time.file_dt = Real(0.5);
  s.stop.enabled = 1;
  s.stop.rate = Real(rate);
  s.stop.hold_time = Real(hold);
  s.name = "column";
  return s;
}

RunSummary run_column(const State& s, const std::string& tag) {
  return run_simulation(test::cpu_run_options(s, test::fresh_dir("stop_" + tag)));
}

TEST(StopCriterion, UndampedWallRunStopsOnTheWindowMean) {
  const RunSummary sum = run_column(loaded_column(5e-3, 0.2), "fires");
  EXPECT_EQ(sum.stop_reason, "strain rate");
  const State last = read_state(sum.last_file);
  EXPECT_LT(double(last.time.t), 1.5);
  EXPECT_GE(double(last.time.t), 0.2);  // not before the window spans hold_time
  EXPECT_GE(double(last.stop.below_since), 0.0);
  EXPECT_NEAR(double(last.time.t) - double(last.stop.below_since), 0.2, 0.02);
  // The wall is still oscillating: its instantaneous rate is far above the threshold.
  std::printf("[stop] at t = %.4f s, wall vz = %.3g m/s (instantaneous rate %.3g 1/s)\n", double(last.time.t),
              double(last.params.top.vz), double(last.params.top.vz / last.params.top.z));
}

TEST(StopCriterion, StrictThresholdRunsToTheEnd) {
  const RunSummary sum = run_column(loaded_column(1e-9, 0.2), "strict");
  EXPECT_EQ(sum.stop_reason, "t_end");
  const State last = read_state(sum.last_file);
  EXPECT_NEAR(double(last.time.t), 1.5, 1e-4);
  EXPECT_EQ(double(last.stop.below_since), -1.0);
}

}  // namespace
}  // namespace tillsim
