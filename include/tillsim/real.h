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

struct Vec3 {
  Real x, y, z;
};

TILLSIM_HD inline Vec3 make_vec3(Real x, Real y, Real z) { return Vec3{x, y, z}; }
TILLSIM_HD inline Vec3 operator+(Vec3 a, Vec3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
TILLSIM_HD inline Vec3 operator-(Vec3 a, Vec3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
TILLSIM_HD inline Vec3 operator-(Vec3 a) { return {-a.x, -a.y, -a.z}; }
TILLSIM_HD inline Vec3 operator*(Real s, Vec3 a) { return {s * a.x, s * a.y, s * a.z}; }
TILLSIM_HD inline Vec3 operator*(Vec3 a, Real s) { return {s * a.x, s * a.y, s * a.z}; }
TILLSIM_HD inline Vec3& operator+=(Vec3& a, Vec3 b) {
  a.x += b.x;
  a.y += b.y;
  a.z += b.z;
  return a;
}
TILLSIM_HD inline Real dot(Vec3 a, Vec3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
TILLSIM_HD inline Vec3 cross(Vec3 a, Vec3 b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
TILLSIM_HD inline Real norm(Vec3 a) { return sqrt(dot(a, a)); }

}  // namespace tillsim
