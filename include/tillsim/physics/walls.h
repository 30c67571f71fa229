// Planar walls seen by grains, and the top wall's equation of motion.
#pragma once
#include "tillsim/params.h"
#include "tillsim/physics/clock.h"

namespace tillsim {

struct Plane {
  Vec3 point;     // a point on the plane, m
  Vec3 normal;    // unit normal pointing into the domain
  Vec3 velocity;  // m/s
  int32_t active;
  Real mu;  // Coulomb coefficient of the grain-wall contact
};

struct WallSet {
  Plane plane[kMaxWalls];
};

// The walls of the current step: bottom plane, top wall, and side walls on non-periodic axes.
// Every wall has the grains' Coulomb coefficient except a top wall with its own (TopWall::own_mu).
TILLSIM_HD inline WallSet make_walls(const SimParams& p) {
  WallSet w;
  const Vec3 o = p.domain.origin, L = p.domain.length;
  const Vec3 zero{0, 0, 0};
  const Real mu = p.material.mu, mu_top = p.top.own_mu ? p.top.mu : p.material.mu;
  w.plane[kWallBottom] = {o, {0, 0, 1}, zero, p.bottom_wall ? 1 : 0, mu};
  w.plane[kWallTop] = {
      {o.x, o.y, Real(p.top.z)}, {0, 0, -1}, {0, 0, p.top.vz}, p.top.mode != int32_t(TopWallMode::kNone), mu_top};
  w.plane[kWallXMin] = {o, {1, 0, 0}, zero, !p.domain.periodic_x, mu};
  w.plane[kWallXMax] = {{o.x + L.x, o.y, o.z}, {-1, 0, 0}, zero, !p.domain.periodic_x, mu};
  w.plane[kWallYMin] = {o, {0, 1, 0}, zero, !p.domain.periodic_y, mu};
  w.plane[kWallYMax] = {{o.x, o.y + L.y, o.z}, {0, -1, 0}, zero, !p.domain.periodic_y, mu};
  return w;
}

// The name of wall w (WallIndex) in messages (host only).
inline const char* wall_name(int32_t w) {
  switch (w) {
    case kWallBottom:
      return "bottom wall";
    case kWallTop:
      return "top wall";
    case kWallXMin:
      return "x-min side wall";
    case kWallXMax:
      return "x-max side wall";
    case kWallYMin:
      return "y-min side wall";
    case kWallYMax:
      return "y-max side wall";
    default:
      return "wall";
  }
}

// Normal stress on the top wall at time t (s, the double clock: clock.h) (sigma_0 + A sin 2 pi f t), Pa.
TILLSIM_HD inline Real top_wall_stress(const TopWall& w, double t) {
  return clock_sinusoid(w.sigma0, w.sigma_amp, w.sigma_freq, t);
}

// Half kick of the top wall's velocity (stress mode) with the grain force `force` (N, +z) at time t (s).
TILLSIM_HD inline void top_wall_half_kick(TopWall& w, double t, Real area, Real half_dt) {
  if (w.mode == int32_t(TopWallMode::kStress)) w.vz += half_dt * (w.force - top_wall_stress(w, t) * area) / w.mass;
  if (w.mode == int32_t(TopWallMode::kVelocity)) w.vz = w.velocity;
  if (w.mode == int32_t(TopWallMode::kFixed) || w.mode == int32_t(TopWallMode::kNone)) w.vz = 0;
}

// The wall's position is a double in every build: a prescribed motion z0 + v t accumulates dt v
// every step, which a float position would round to its spacing (at z = 0.1 m, 7.5e-9 m: a wall at
// 1 mm/s with dt = 1e-6 s would not move). dt v is exact in double when both are float.
TILLSIM_HD inline void top_wall_drift(TopWall& w, Real dt) { w.z += double(dt) * double(w.vz); }

}  // namespace tillsim
