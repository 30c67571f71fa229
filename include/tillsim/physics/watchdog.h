// Per-grain health checks of the run watchdog (host+device): non-finite values, grains outside
// the domain, grains moving or spinning too far per step, overlaps that are too large. Both backends call
// these; the driver turns the first problem into a one-line RunError (tillsim/watchdog.h).
#pragma once
#include "tillsim/physics/contact_gather.h"
#include "tillsim/physics/neighbour_walk.h"

namespace tillsim {

// Problem codes in order of priority (a lower code is reported first).
enum WatchdogCode : uint32_t {
  kWatchOk = 0,
  kWatchNonFinite = 1,  // position, velocity, angular velocity, force or torque not finite
  kWatchOutside = 2,    // centre outside the domain on a bounded axis (z always)
  kWatchTooFast = 3,    // |v| dt > step_fraction * r
  kWatchOverlap = 4,    // overlap > overlap_fraction * smaller radius (grain or wall)
  kWatchWall = 5,       // the top wall left the domain (or is not finite)
  kWatchSpin = 6,       // |w| dt > step_fraction: the surface turns more than that fraction of r per step
};

struct WatchdogLimits {
  Real step_fraction = Real(0.1);     // of the grain's radius per step
  Real overlap_fraction = Real(0.5);  // of the smaller radius (soft test materials reach 0.1-0.2 legitimately)
};

// False for inf and NaN (T: Real, or the top wall's double position).
template <class T>
TILLSIM_HD inline bool watchdog_finite(T v) {
  return v - v == T(0);
}

// The problem of slot s that does not need its neighbours (kWatchOk when none).
TILLSIM_HD inline uint32_t watchdog_grain(uint32_t s, const GrainView& g, const SimParams& p,
                                          const WatchdogLimits& lim) {
  const Real a[15] = {g.x[s],  g.y[s],  g.z[s],  g.vx[s], g.vy[s], g.vz[s], g.wx[s], g.wy[s],
                      g.wz[s], g.fx[s], g.fy[s], g.fz[s], g.tx[s], g.ty[s], g.tz[s]};
  for (int k = 0; k < 15; ++k)
    if (!watchdog_finite(a[k])) return kWatchNonFinite;
  const Domain& d = p.domain;
  if (!d.periodic_x && (g.x[s] < d.origin.x || g.x[s] > d.origin.x + d.length.x)) return kWatchOutside;
  if (!d.periodic_y && (g.y[s] < d.origin.y || g.y[s] > d.origin.y + d.length.y)) return kWatchOutside;
  if (g.z[s] < d.origin.z || g.z[s] > d.origin.z + d.length.z) return kWatchOutside;
  const Real v2 = g.vx[s] * g.vx[s] + g.vy[s] * g.vy[s] + g.vz[s] * g.vz[s];
  const Real lim_v = lim.step_fraction * g.r[s];
  if (v2 * p.dt * p.dt > lim_v * lim_v) return kWatchTooFast;
  // A grain's surface moves |w| r dt per step: the same bound as for its centre.
  const Real w2 = g.wx[s] * g.wx[s] + g.wy[s] * g.wy[s] + g.wz[s] * g.wz[s];
  if (w2 * p.dt * p.dt > lim.step_fraction * lim.step_fraction) return kWatchSpin;
  return kWatchOk;
}

// Largest overlap of slot s with another grain or an active wall, as a fraction of the smaller
// radius (0 when it touches nothing); *partner gets the partner's id or wall code. Needs the cell
// bounds of the current positions (g.cell_start/cell_end after the last bin).
TILLSIM_HD inline Real watchdog_overlap(uint32_t s, const GrainView& g, const CellGrid& grid, const WallSet& walls,
                                        uint32_t* partner) {
  const Vec3 xi{g.x[s], g.y[s], g.z[s]};
  const Real ri = g.r[s];
  Real worst = 0;
  *partner = kNoPartner;
  const int32_t cx = cell_coord(xi.x, grid.origin.x, grid.inv_size.x, grid.nx);
  const int32_t cy = cell_coord(xi.y, grid.origin.y, grid.inv_size.y, grid.ny);
  const int32_t cz = cell_coord(xi.z, grid.origin.z, grid.inv_size.z, grid.nz);
  for_each_neighbour(grid, cx, cy, cz, [&](int32_t ix, int32_t iy, int32_t iz) {
    const uint32_t c = cell_index(ix, iy, iz, grid);
    for (uint32_t t = g.cell_start[c]; t < g.cell_end[c]; ++t) {
      if (t == s) continue;
      Vec3 d;
      Real dist2;
      const Real rj = g.r[t];
      if (!pair_touching(xi, ri, Vec3{g.x[t], g.y[t], g.z[t]}, rj, grid, &d, &dist2)) continue;
      const Real ratio = (ri + rj - sqrt(dist2)) / (ri < rj ? ri : rj);
      if (ratio > worst) worst = ratio, *partner = g.id[t];
    }
  });
  for (int32_t w = 0; w < kMaxWalls; ++w) {
    Real delta;
    if (!wall_touching(walls.plane[w], xi, ri, &delta)) continue;
    const Real ratio = delta / ri;
    if (ratio > worst) worst = ratio, *partner = kWallPartnerBase + uint32_t(w);
  }
  return worst;
}

// kWatchWall when the top wall is active and outside (origin.z, origin.z + length.z] or not finite.
TILLSIM_HD inline uint32_t watchdog_top_wall(const TopWall& w, const Domain& d) {
  if (w.mode == int32_t(TopWallMode::kNone)) return kWatchOk;
  if (!watchdog_finite(w.z) || !watchdog_finite(w.vz)) return kWatchWall;
  if (!(w.z > d.origin.z) || w.z > d.origin.z + d.length.z) return kWatchWall;
  return kWatchOk;
}

}  // namespace tillsim
