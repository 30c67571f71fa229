// The CPU backend's lane type: the number type of the contact law (physics/contact_law.h) for
// Lanes::size contacts at once, one per lane of a vector register (std::experimental::simd's
// native width: 2 doubles with SSE2, 4 with AVX2). Each operation is the IEEE operation of
// every lane (+, -, *, / and sqrt are correctly rounded, unary minus flips the sign bit, the
// comparisons are the ordered ones of C++), so a lane gets the bits of the Real evaluation of
// its contact; the branches of the law become any_lane / lane_select on the same conditions.
// The build has no floating-point contraction (-ffp-contract=off), so no lane fuses a multiply
// and an add that the Real evaluation rounds twice.
#pragma once
#include <experimental/simd>

#if defined(__AVX2__) && !defined(TILLSIM_SINGLE_PRECISION)
#include <immintrin.h>
#define TILLSIM_CPU_LANES_PAIRED_ROOTS 1
#endif

#include "tillsim/real.h"

namespace tillsim {
// A namespace of its own, so that its sqrt (found by argument-dependent lookup for Lanes) does not
// hide the Real sqrt from the law's text in namespace tillsim.
namespace cpu_lanes {

struct LaneMask {
  std::experimental::native_simd_mask<Real> m;
};

struct Lanes {
  using V = std::experimental::native_simd<Real>;
  static constexpr int size = int(V::size());
  V v;

  Lanes() = default;
  Lanes(Real a) : v(a) {}  // NOLINT: implicit, a Real of the law's text is that value in every lane
  explicit Lanes(V a) : v(a) {}
  static_assert(V::size() % 2 == 0, "the two sides of a pair share a register");
  // Lane i from f(i), i = 0 .. size - 1.
  template <class F>
  static Lanes from(F&& f) {
    return Lanes(V([&](auto i) { return Real(f(int(i))); }));
  }
  Real operator[](int i) const { return v[i]; }
};

inline Lanes operator+(Lanes a, Lanes b) { return Lanes(a.v + b.v); }
inline Lanes operator-(Lanes a, Lanes b) { return Lanes(a.v - b.v); }
inline Lanes operator*(Lanes a, Lanes b) { return Lanes(a.v * b.v); }
#if defined(TILLSIM_CPU_LANES_PAIRED_ROOTS)
// Four doubles (AVX2). When lanes 0, 1 and lanes 2, 3 hold the same bits (the two sides of a
// contact have the same |d|^2, |d_t|^2, |f_t|^2 and stiffness, so the same roots and quotients:
// contact_gather.h), a root or quotient takes one two-lane instruction for both pairs instead of
// a four-lane one: the divider, the step's bottleneck, does half the work, and each lane has the
// bits of its own operation (the same operation on the same bits).
inline bool pairs_equal(__m256d x) {
  const __m256i a = _mm256_castpd_si256(x), b = _mm256_castpd_si256(_mm256_permute_pd(x, 0x5));
  return _mm256_movemask_pd(_mm256_castsi256_pd(_mm256_cmpeq_epi64(a, b))) == 0xF;
}
inline __m128d even_lanes(__m256d x) {  // (x0, x2)
  return _mm_unpacklo_pd(_mm256_castpd256_pd128(x), _mm256_extractf128_pd(x, 1));
}
inline Lanes paired(__m128d r) {  // (r0, r0, r1, r1)
  return Lanes(Lanes::V(_mm256_permute4x64_pd(_mm256_castpd128_pd256(r), 0x50)));
}
inline Lanes operator/(Lanes a, Lanes b) {
  const __m256d x = static_cast<__m256d>(a.v), y = static_cast<__m256d>(b.v);
  if (pairs_equal(x) && pairs_equal(y)) return paired(_mm_div_pd(even_lanes(x), even_lanes(y)));
  return Lanes(a.v / b.v);
}
inline Lanes sqrt(Lanes a) {
  const __m256d x = static_cast<__m256d>(a.v);
  if (pairs_equal(x)) return paired(_mm_sqrt_pd(even_lanes(x)));
  return Lanes(std::experimental::sqrt(a.v));
}
#else
inline Lanes operator/(Lanes a, Lanes b) { return Lanes(a.v / b.v); }
inline Lanes sqrt(Lanes a) { return Lanes(std::experimental::sqrt(a.v)); }
#endif
inline Lanes operator-(Lanes a) { return Lanes(-a.v); }
inline Lanes& operator+=(Lanes& a, Lanes b) { return a = a + b; }
inline LaneMask operator<(Lanes a, Lanes b) { return {a.v < b.v}; }
inline LaneMask operator>(Lanes a, Lanes b) { return {a.v > b.v}; }

inline bool any_lane(LaneMask c) { return std::experimental::any_of(c.m); }
inline Lanes lane_select(LaneMask c, Lanes a, Lanes b) {
  Lanes r = b;
  std::experimental::where(c.m, r.v) = a.v;
  return r;
}
inline Vec3T<Lanes> lane_select(LaneMask c, Vec3T<Lanes> a, Vec3T<Lanes> b) {
  return {lane_select(c, a.x, b.x), lane_select(c, a.y, b.y), lane_select(c, a.z, b.z)};
}

// Lane i from lane i ^ 1 (neighbouring lanes exchanged; the width is even): a data move, no
// arithmetic.
inline Lanes swap_neighbours(Lanes a) { return Lanes::from([&](int i) { return a[i ^ 1]; }); }
inline Vec3T<Lanes> swap_neighbours(const Vec3T<Lanes>& a) {
  return {swap_neighbours(a.x), swap_neighbours(a.y), swap_neighbours(a.z)};
}

// Vector lane i from f(i) (a Vec3).
template <class F>
inline Vec3T<Lanes> lanes_from(F&& f) {
  return {Lanes::from([&](int i) { return f(i).x; }), Lanes::from([&](int i) { return f(i).y; }),
          Lanes::from([&](int i) { return f(i).z; })};
}
inline Vec3 lane(const Vec3T<Lanes>& a, int i) { return {a.x[i], a.y[i], a.z[i]}; }

}  // namespace cpu_lanes
using cpu_lanes::lane;
using cpu_lanes::Lanes;
using cpu_lanes::lanes_from;
using cpu_lanes::swap_neighbours;
}  // namespace tillsim
