// The exact sum of doubles (ExactSum) and the sums over the grains built on it (GrainSums): the
// same bits in any order and over any split, each rounded once to the nearest double.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "test_support.h"
#include "tillsim/exact_sum.h"
#include "tillsim/grain_sums.h"
#include "tillsim/run/run_log.h"
#include "tillsim/stop_criterion.h"

namespace tillsim {
namespace {

__extension__ typedef __int128 Int128;  // (GCC and Clang: the exact total of the terms below)

double exact(const std::vector<double>& terms) {
  ExactSum s;
  for (double x : terms) s.add(x);
  return s.value();
}

TEST(ExactSum, RoundsTheExactSumOnce) {
  EXPECT_EQ(exact({}), 0.0);
  EXPECT_EQ(exact({1e100, 1.0, -1e100}), 1.0);         // a running sum gives 0
  EXPECT_EQ(exact({0.1, 0.2, 0.3}), 0.6);              // (0.1 + 0.2) + 0.3 is 0.6000000000000001
  EXPECT_EQ(exact({1.0, std::ldexp(1.0, -53)}), 1.0);  // a tie: to even
  EXPECT_EQ(exact({1.0, std::ldexp(1.0, -53), std::ldexp(1.0, -105)}), 1.0 + std::ldexp(1.0, -52));  // past it
  EXPECT_EQ(exact({1.0 + std::ldexp(1.0, -52), std::ldexp(1.0, -53)}), 1.0 + std::ldexp(1.0, -51));  // tie, odd
  const double tiny = std::numeric_limits<double>::denorm_min();
  EXPECT_EQ(exact({tiny, tiny, tiny}), 3 * tiny);
  EXPECT_EQ(exact({-2.5, 1.0}), -1.5);
  EXPECT_EQ(exact({-1e300, 1e-300}), -1e300);
  const double big = std::numeric_limits<double>::max();
  EXPECT_EQ(exact({big, -big, big}), big);
  EXPECT_EQ(exact({big, big}), std::numeric_limits<double>::infinity());
  EXPECT_EQ(exact({-0.0}), 0.0);
}

TEST(ExactSum, KeepsNaNAndInfinities) {
  const double inf = std::numeric_limits<double>::infinity(), nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_TRUE(std::isnan(exact({1.0, nan, 2.0})));
  EXPECT_EQ(exact({1.0, inf}), inf);
  EXPECT_EQ(exact({-inf, 1.0}), -inf);
  EXPECT_TRUE(std::isnan(exact({inf, -inf})));
}

// Terms of k 2^-20 with |k| < 2^40: their sum times 2^20 is an int64, and its conversion to
// double is the correctly rounded sum.
TEST(ExactSum, IsTheCorrectlyRoundedSumInEveryOrder) {
  std::mt19937_64 rng(7);
  std::uniform_int_distribution<int64_t> k(-(int64_t(1) << 40), int64_t(1) << 40);
  std::vector<double> terms(5000);
  int64_t total = 0;
  for (double& x : terms) {
    const int64_t v = k(rng) >> (rng() % 40);  // magnitudes over 40 binades
    x = std::ldexp(double(v), -20);
    total += v;
  }
  const double want = std::ldexp(double(total), -20);
  EXPECT_EQ(exact(terms), want);
  for (int order = 0; order < 3; ++order) {
    std::shuffle(terms.begin(), terms.end(), rng);
    EXPECT_EQ(exact(terms), want);
  }
  // Split in three and merged, or added as words (what the ranks of a decomposed run add).
  ExactSum a, b, c;
  for (size_t i = 0; i < terms.size(); ++i) (i % 3 == 0 ? a : i % 3 == 1 ? b : c).add(terms[i]);
  ExactSum merged = a;
  merged.merge(b);
  merged.merge(c);
  EXPECT_EQ(merged.value(), want);
  ExactSum::Words w = a.words();
  for (const ExactSum* s : {&b, &c})
    for (int i = 0; i < ExactSum::kWords; ++i) w[size_t(i)] += s->words()[size_t(i)];
  EXPECT_EQ(ExactSum::from_words(w).value(), want);
}

// The terms above add without rounding in any order (every partial sum is below 2^53 units of
// 2^-20), so they cannot tell an exact sum from a running one. These span 110 binades: a running
// sum rounds, and differs between orders, while the exact one is the correctly rounded sum of the
// 128-bit integer total (units of 2^-60), whatever the order.
TEST(ExactSum, IsTheCorrectlyRoundedSumOfTermsOverManyBinadesInEveryOrder) {
  std::mt19937_64 rng(3);
  std::vector<double> terms(2000);
  Int128 total = 0;
  for (double& x : terms) {
    const int64_t v = int64_t(rng() >> 24) - (int64_t(1) << 39);  // |v| <= 2^39
    const int shift = int(rng() % 71);                             // units of 2^-60 to 2^10
    x = std::ldexp(double(v), shift - 60);
    total += Int128(v) * (Int128(1) << shift);  // (v may be negative)
  }
  const double want = std::ldexp(double(total), -60);  // (one rounding: __int128 to double)
  bool running_differs = false;
  for (int order = 0; order < 4; ++order) {
    std::shuffle(terms.begin(), terms.end(), rng);
    EXPECT_EQ(exact(terms), want) << "order " << order;
    double running = 0;
    for (double x : terms) running += x;
    running_differs = running_differs || running != want;
  }
  EXPECT_TRUE(running_differs) << "terms that a running sum adds exactly test nothing here";
}

TEST(ExactSum, CarriesThroughManyTermsOfFullDigits) {
  // A 53-bit mantissa of ones across three digits, 10^6 times: the digits grow past 32 bits and
  // their carries move up at value().
  ExactSum s;
  const double x = std::ldexp(double((int64_t(1) << 53) - 1), -20);
  for (int i = 0; i < 1000000; ++i) s.add(x);
  EXPECT_EQ(s.value(), x * 1e6);  // x * 10^6 needs no more than 53 + 20 bits: one rounding, as here
}

// The run log's row and the rest test from the sums of any split of the grains: the bits of
// the whole state's.
TEST(GrainSums, AnySplitOfTheGrainsGivesTheSameFigures) {
  test::LatticePacking o;
  o.nx = 6, o.ny = 5, o.nz = 4;
  State s = test::lattice_packing(3, o);
  std::mt19937_64 rng(11);
  std::normal_distribution<double> speed(0.0, 0.3);
  for (size_t i = 0; i < s.grains.size(); ++i) {
    s.grains.vx[i] = Real(speed(rng)), s.grains.vz[i] = Real(speed(rng)), s.grains.wy[i] = Real(10 * speed(rng));
    s.grains.radius[i] *= Real(1 + 0.1 * speed(rng));
  }
  s.grains.flags[4] = 1;  // a prescribed grain: not in the rest test
  const GrainSums whole = grain_sums(s);
  GrainSums parts[3];
  std::vector<size_t> order(s.grains.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::shuffle(order.begin(), order.end(), rng);
  for (size_t k = 0; k < order.size(); ++k) {
    const size_t i = order[k];
    GrainMotion m;
    m.r = s.grains.radius[i], m.z = s.grains.z[i];
    m.vx = s.grains.vx[i], m.vy = s.grains.vy[i], m.vz = s.grains.vz[i];
    m.wx = s.grains.wx[i], m.wy = s.grains.wy[i], m.wz = s.grains.wz[i];
    m.flags = s.grains.flags[i];
    parts[k % 3].add_grain(m, s.params.material.rho_s);
  }
  parts[0].merge(parts[1]);
  parts[0].merge(parts[2]);
  parts[0].contacts = whole.contacts;  // (the history rows: counted from the state here)
  BackendStatus st;
  st.top = s.params.top;
  const std::string a = format_run_log_row(measure_run_log_row(whole, s.params, st));
  EXPECT_EQ(a, format_run_log_row(measure_run_log_row(parts[0], s.params, st)));
  EXPECT_EQ(a, format_run_log_row(measure_run_log_row(s, st)));
  EXPECT_EQ(grain_rest_rate(whole, 0.1), grain_rest_rate(parts[0], 0.1));
  EXPECT_GT(grain_rest_rate(whole, 0.1), 0.0);
  EXPECT_EQ(whole.ke_translational.value(), parts[0].ke_translational.value());
  EXPECT_EQ(whole.ke_rotational.value(), parts[0].ke_rotational.value());
  EXPECT_EQ(whole.volume.value(), parts[0].volume.value());
  EXPECT_EQ(whole.highest, parts[0].highest);
  EXPECT_EQ(whole.grains, s.grains.size());
}

}  // namespace
}  // namespace tillsim
