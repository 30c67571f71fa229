#include "tillsim/exact_sum.h"

#include <cmath>
#include <cstring>
#include <limits>

namespace tillsim {

namespace {

constexpr int64_t kMask = (int64_t(1) << 32) - 1;
// Adds between normalizations: each digit gains less than 2^33 per add, so 2^29 adds stay far
// below 2^63.
constexpr int64_t kMaxPending = int64_t(1) << 29;

int bit_length(uint64_t v) {
  int n = 0;
  while (v) ++n, v >>= 1;
  return n;
}

}  // namespace

void ExactSum::add(double x) {
  uint64_t u;
  std::memcpy(&u, &x, sizeof u);
  const bool negative = (u >> 63) != 0;
  const int e = int((u >> 52) & 0x7FF);
  uint64_t m = u & ((uint64_t(1) << 52) - 1);
  if (e == 0x7FF) {  // inf or NaN
    if (m != 0)
      ++nan_;
    else if (negative)
      ++neg_inf_;
    else
      ++pos_inf_;
    return;
  }
  if (m == 0 && e == 0) return;  // +-0
  // x = m 2^(pos - 1074): a subnormal has pos 0, a normal number its hidden bit.
  int pos = 0;
  if (e != 0) m |= uint64_t(1) << 52, pos = e - 1;
  const int k = pos >> 5, shift = pos & 31;
  const uint64_t lo = (m & uint64_t(kMask)) << shift;  // < 2^63
  const uint64_t hi = (m >> 32) << shift;              // < 2^52
  const int64_t sign = negative ? -1 : 1;
  d_[size_t(k)] += sign * int64_t(lo & uint64_t(kMask));
  d_[size_t(k + 1)] += sign * int64_t((lo >> 32) + (hi & uint64_t(kMask)));
  d_[size_t(k + 2)] += sign * int64_t(hi >> 32);
  if (++pending_ >= kMaxPending) normalize();
}

// Carries up: every digit but the top one in [0, 2^32) (a negative digit borrows from the next).
void ExactSum::normalize() {
  for (int i = 0; i + 1 < kDigits; ++i) {
    const int64_t v = d_[size_t(i)];
    const int64_t carry = v >= 0 ? v >> 32 : -((-v + kMask) >> 32);  // floor(v / 2^32)
    d_[size_t(i)] = v - carry * (int64_t(1) << 32);
    d_[size_t(i + 1)] += carry;
  }
  pending_ = 0;
}

void ExactSum::merge(const ExactSum& other) {
  ExactSum b = other;
  b.normalize();
  normalize();
  for (int i = 0; i < kDigits; ++i) d_[size_t(i)] += b.d_[size_t(i)];
  nan_ += b.nan_, pos_inf_ += b.pos_inf_, neg_inf_ += b.neg_inf_;
  normalize();
}

ExactSum::Words ExactSum::words() const {
  ExactSum n = *this;
  n.normalize();
  Words w{};
  for (int i = 0; i < kDigits; ++i) w[size_t(i)] = n.d_[size_t(i)];
  w[kDigits] = n.nan_, w[kDigits + 1] = n.pos_inf_, w[kDigits + 2] = n.neg_inf_;
  return w;
}

ExactSum ExactSum::from_words(const Words& w) {
  ExactSum s;
  for (int i = 0; i < kDigits; ++i) s.d_[size_t(i)] = w[size_t(i)];
  s.nan_ = w[kDigits], s.pos_inf_ = w[kDigits + 1], s.neg_inf_ = w[kDigits + 2];
  s.normalize();
  return s;
}

double ExactSum::value() const {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  if (nan_ > 0 || (pos_inf_ > 0 && neg_inf_ > 0)) return std::numeric_limits<double>::quiet_NaN();
  if (pos_inf_ > 0) return kInf;
  if (neg_inf_ > 0) return -kInf;
  ExactSum n = *this;
  n.normalize();
  // The magnitude as digits in [0, 2^32) (a negative sum negated: digits 0 - d, carried again).
  const bool negative = n.d_[kDigits - 1] < 0;
  if (negative) {
    for (int64_t& v : n.d_) v = -v;
    n.normalize();
  }
  int top = kDigits - 1;
  while (top >= 0 && n.d_[size_t(top)] == 0) --top;
  if (top < 0) return 0.0;
  // The 64 bits below the highest set bit, and whether any bit below them is set (sticky).
  const int nbits = 32 * top + bit_length(uint64_t(n.d_[size_t(top)]));
  const auto bit = [&](int i) { return i >= 0 && ((uint64_t(n.d_[size_t(i >> 5)]) >> (i & 31)) & 1) != 0; };
  uint64_t t = 0;
  for (int i = nbits - 1; i >= nbits - 64; --i) t = (t << 1) | uint64_t(bit(i));
  bool sticky = false;
  for (int i = nbits - 65; i >= 0 && !sticky; --i) sticky = bit(i);
  // 53 bits of mantissa, rounded to nearest, ties to even. Fewer than 54 bits: exact (the low
  // bits of t are then zeros shifted in, and a value below 2^-1021 has a spacing of 2^-1074,
  // the accumulator's unit).
  uint64_t mant = t >> 11;
  const uint64_t rest = t & 0x7FF;
  if (rest > 0x400 || (rest == 0x400 && (sticky || (mant & 1)))) ++mant;
  const int exponent = nbits - 53 - 1074;
  const double v = std::ldexp(double(mant), exponent);  // (mant = 2^53 after a carry is exact too)
  return negative ? -v : v;
}

}  // namespace tillsim
