// The exact sum of doubles: every term is added into a fixed-point accumulator wide enough for
// any finite double (2^-1074 to 2^1024), so the sum depends on no order and no grouping, and
// value() rounds it once to the nearest double (ties to even). A run decomposed over processes
// adds each process's terms into its own accumulator and adds the accumulators (an integer
// sum, exact): the figures of one process, bit for bit, without gathering the terms.
#pragma once
#include <array>
#include <cstdint>

namespace tillsim {

class ExactSum {
 public:
  // 32-bit digits from 2^-1074 up, each held in an int64 so that carries wait (normalize()).
  static constexpr int kDigits = 68;
  // The accumulator as plain integers (digits, then the counts of NaN, +inf and -inf terms):
  // adding these element by element adds two sums.
  static constexpr int kWords = kDigits + 3;
  using Words = std::array<int64_t, kWords>;

  void add(double x);
  ExactSum& operator+=(double x) {
    add(x);
    return *this;
  }
  void merge(const ExactSum& other);
  // The exact sum rounded to the nearest double; NaN when a term was NaN or infinities of both
  // signs were added, +-inf for infinite terms of one sign (or a sum beyond the largest double).
  double value() const;

  // Each digit in [0, 2^32) but the top one (which carries the sign): a form in which the words
  // of many sums add without overflow.
  Words words() const;
  static ExactSum from_words(const Words& w);

 private:
  void normalize();
  std::array<int64_t, kDigits> d_{};
  int64_t nan_ = 0, pos_inf_ = 0, neg_inf_ = 0;
  int64_t pending_ = 0;  // adds since the last normalize (each digit grows by < 2^33 per add)
};

}  // namespace tillsim
