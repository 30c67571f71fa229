// scan_overlaps: the overlapping grain pairs of a state (validation, `tillsim info`) equal those of
// a scan of every pair, for any mix of sizes, and take near-linear time when one grain is far
// larger than the rest.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <random>

#include "test_support.h"
#include "tillsim/grain_pairs.h"

namespace tillsim {
namespace {

// Every pair, with the rules of OverlapScan: counts up to cap + 1, the worst ratio with the
// lowest (i, j) among equals, the pairs above `bound`, the first grain over cap.
OverlapScan every_pair(const State& s, uint32_t cap, double bound) {
  const GrainArrays& g = s.grains;
  const size_t n = g.size();
  CellGrid geo;  // (pair_touching reads only the lengths and periodic flags)
  geo.length = s.params.domain.length;
  geo.periodic_x = s.params.domain.periodic_x, geo.periodic_y = s.params.domain.periodic_y;
  OverlapScan out;
  out.partners.assign(n, 0);
  for (size_t i = 0; i < n; ++i)
    for (size_t j = i + 1; j < n; ++j) {
      Vec3 d;
      Real d2;
      if (!pair_touching(Vec3{g.x[i], g.y[i], g.z[i]}, g.radius[i], Vec3{g.x[j], g.y[j], g.z[j]}, g.radius[j], geo, &d,
                         &d2))
        continue;
      out.partners[i] = std::min(out.partners[i] + 1, cap + 1);
      out.partners[j] = std::min(out.partners[j] + 1, cap + 1);
      const double ratio = (double(g.radius[i]) + double(g.radius[j]) - std::sqrt(double(d2))) /
                           double(std::min(g.radius[i], g.radius[j]));
      if (ratio > bound) ++out.above;
      if (ratio > out.worst) out.worst = ratio, out.worst_i = i, out.worst_j = j;
    }
  for (size_t i = 0; i < n && out.first_over_cap == SIZE_MAX; ++i)
    if (out.partners[i] > cap) out.first_over_cap = i;
  return out;
}

void expect_same(const OverlapScan& got, const OverlapScan& want, bool pairs_too) {
  ASSERT_EQ(got.partners.size(), want.partners.size());
  for (size_t i = 0; i < want.partners.size(); ++i) ASSERT_EQ(got.partners[i], want.partners[i]) << "grain " << i;
  EXPECT_EQ(got.first_over_cap, want.first_over_cap);
  if (!pairs_too) return;
  EXPECT_EQ(got.worst, want.worst);
  EXPECT_EQ(got.worst_i, want.worst_i);
  EXPECT_EQ(got.worst_j, want.worst_j);
  EXPECT_EQ(got.above, want.above);
}

// n grains at random places with radii spread over two decades, a few large ones and one huge.
State mixed_sizes(size_t n, uint64_t seed, bool periodic) {
  State s = test::empty_state({-0.5, 0.25, 0}, test::v3(1.2, 1.0, 0.8), periodic);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  for (size_t k = 0; k < n; ++k) {
    double r = std::min(0.16, 0.004 * std::pow(10.0, 2.0 * u(rng) * u(rng) * u(rng)));  // mostly small
    if (k == n / 3) r = 0.165;  // huge (a periodic length holds 6 of its radii)
    const Domain& d = s.params.domain;
    test::add_grain(s,
                    test::v3(double(d.origin.x) + u(rng) * double(d.length.x),
                             double(d.origin.y) + u(rng) * double(d.length.y), u(rng) * double(d.length.z)),
                    Real(r));
  }
  return s;
}

TEST(GrainPairs, EqualAScanOfEveryPairForMixedSizes) {
  for (bool periodic : {false, true})
    for (uint64_t seed : {1u, 2u, 3u}) {
      SCOPED_TRACE(testing::Message() << "periodic " << periodic << " seed " << seed);
      const State s = mixed_sizes(2500, seed, periodic);
      expect_same(scan_overlaps(s, 256, 0.05), every_pair(s, 256, 0.05), true);
    }
}

// Grains over the cap (counts saturate at cap + 1; the walk of such a grain stops there, so only
// the counts are the same as a scan of every pair).
TEST(GrainPairs, CountsUpToTheCapForMixedSizes) {
  const State s = mixed_sizes(1500, 4, true);
  for (uint32_t cap : {1u, 3u, 12u}) expect_same(scan_overlaps(s, cap, 0.05), every_pair(s, cap, 0.05), false);
}

TEST(GrainPairs, EqualOverlapsAreReportedByTheLowestPair) {
  // Grain 0 overlaps grains 1 (the cell above along x) and 2 (the cell below) by exactly the same
  // amount: the worst pair is (0, 1), whatever order the cells are walked in.
  State s = test::empty_state({0, 0, 0}, test::v3(16, 1, 1), false);
  for (double x : {8.0, 8.875, 7.125}) test::add_grain(s, test::v3(x, 0.5, 0.5), Real(0.5));
  const OverlapScan scan = scan_overlaps(s, 16, 0.05);
  EXPECT_EQ(scan.worst, 0.25);
  EXPECT_EQ(scan.worst_i, 0u);
  EXPECT_EQ(scan.worst_j, 1u);
  expect_same(scan, every_pair(s, 16, 0.05), true);
}

// One grain of a quarter of the box among 200,000 grains of a thousandth: the cells of a single
// grid would be sized by the huge grain and hold ~25,000 grains each (a quadratic scan).
TEST(GrainPairs, OneHugeGrainAmongManyTinyOnesIsNearLinear) {
  State s = test::empty_state({0, 0, 0}, test::v3(1, 1, 1), false);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(0, 1);
  const size_t n = 200000;
  GrainArrays& g = s.grains;
  g.resize(n + 1);
  for (size_t k = 0; k <= n; ++k) {
    g.x[k] = Real(k < n ? u(rng) : 0.5), g.y[k] = Real(k < n ? u(rng) : 0.5), g.z[k] = Real(k < n ? u(rng) : 0.5);
    g.radius[k] = Real(k < n ? 0.001 : 0.25);
  }
  const auto t0 = std::chrono::steady_clock::now();
  const OverlapScan scan = scan_overlaps(s, 256, 0.05);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_LT(seconds, 5.0);
  std::printf("scan of %zu grains: %.3f s\n", n + 1, seconds);
  // The huge grain's partners: grains whose centre lies within 0.251 of it (far over the cap).
  uint32_t touching = 0;
  for (size_t i = 0; i < n; ++i) {
    const double dx = g.x[i] - 0.5, dy = g.y[i] - 0.5, dz = g.z[i] - 0.5;
    if (dx * dx + dy * dy + dz * dz < 0.251 * 0.251) ++touching;
  }
  ASSERT_GT(touching, 257u);
  EXPECT_EQ(scan.partners[n], 257u);
  EXPECT_EQ(scan.first_over_cap, n);  // (the tiny grains have a few partners each)
  uint64_t sum = 0;
  for (size_t i = 0; i < n; ++i) sum += scan.partners[i];
  EXPECT_GE(sum, uint64_t(touching));  // every grain the huge one holds counts it
}

}  // namespace
}  // namespace tillsim
