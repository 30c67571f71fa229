// Scalar and 3-vector types shared by host and device code.
// Real is double by default; a float build is chosen with -DTILLSIM_PRECISION=float (CMake).
#pragma once
#include <cmath>
#include <cstdint>

#if defined(__CUDACC__)
#define TILLSIM_HD __host__ __device__
#else
#define TILLSIM_HD
#endif

namespace tillsim {

#if defined(TILLSIM_SINGLE_PRECISION)
using Real = float;
#else
using Real = double;
#endif

constexpr Real kPi = Real(3.14159265358979323846);

// A 3-vector of number type T: Real (Vec3), or a lane type that holds several contacts' values
// (the CPU backend's pair pass, src/cpu_lanes.h) with the same element-wise arithmetic, so the
// contact law is one text for both (physics/contact_law.h).
template <class T>
struct Vec3T {
  T x, y, z;
};
using Vec3 = Vec3T<Real>;

// The scalar factor of `s * a` takes T without deducing it, so that a Real (or an integer
// literal) multiplies a Vec3T of any number type.
template <class T>
struct NoDeduce {
  using type = T;
};
template <class T>
using NoDeduceT = typename NoDeduce<T>::type;

TILLSIM_HD inline Vec3 make_vec3(Real x, Real y, Real z) { return Vec3{x, y, z}; }
template <class T>
TILLSIM_HD inline Vec3T<T> operator+(Vec3T<T> a, Vec3T<T> b) {
  return {a.x + b.x, a.y + b.y, a.z + b.z};
}
template <class T>
TILLSIM_HD inline Vec3T<T> operator-(Vec3T<T> a, Vec3T<T> b) {
  return {a.x - b.x, a.y - b.y, a.z - b.z};
}
template <class T>
TILLSIM_HD inline Vec3T<T> operator-(Vec3T<T> a) {
  return {-a.x, -a.y, -a.z};
}
template <class T>
TILLSIM_HD inline Vec3T<T> operator*(NoDeduceT<T> s, Vec3T<T> a) {
  return {s * a.x, s * a.y, s * a.z};
}
template <class T>
TILLSIM_HD inline Vec3T<T> operator*(Vec3T<T> a, NoDeduceT<T> s) {
  return {s * a.x, s * a.y, s * a.z};
}
template <class T>
TILLSIM_HD inline Vec3T<T>& operator+=(Vec3T<T>& a, Vec3T<T> b) {
  a.x += b.x;
  a.y += b.y;
  a.z += b.z;
  return a;
}
template <class T>
TILLSIM_HD inline T dot(Vec3T<T> a, Vec3T<T> b) {
  return a.x * b.x + a.y * b.y + a.z * b.z;
}
template <class T>
TILLSIM_HD inline Vec3T<T> cross(Vec3T<T> a, Vec3T<T> b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
template <class T>
TILLSIM_HD inline T norm(Vec3T<T> a) {
  return sqrt(dot(a, a));
}

// A branch of a law written once for Real and for a lane type (Vec3T's comment): the condition
// of a comparison is a bool for Real and a mask of lanes for a lane type (src/cpu_lanes.h gives
// its overloads). any_lane: whether the branch is taken in some lane; lane_select: a where the
// condition holds, else b, lane by lane (for Real the ?: of the branch, the same value).
TILLSIM_HD inline bool any_lane(bool c) { return c; }
template <class T>
TILLSIM_HD inline T lane_select(bool c, T a, T b) {
  return c ? a : b;
}

}  // namespace tillsim
