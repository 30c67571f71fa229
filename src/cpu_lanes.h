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
inline Lanes operator/(Lanes a, Lanes b) { return Lanes(a.v / b.v); }
inline Lanes operator-(Lanes a) { return Lanes(-a.v); }
inline Lanes& operator+=(Lanes& a, Lanes b) { return a = a + b; }
inline LaneMask operator<(Lanes a, Lanes b) { return {a.v < b.v}; }
inline LaneMask operator>(Lanes a, Lanes b) { return {a.v > b.v}; }
inline Lanes sqrt(Lanes a) { return Lanes(std::experimental::sqrt(a.v)); }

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
