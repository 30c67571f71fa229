// The consolidation stop criterion: the mean volumetric strain rate over a window of hold_time.
#include <gtest/gtest.h>

#include <cmath>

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

}  // namespace
}  // namespace tillsim
