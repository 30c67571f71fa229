// Per-grain gather of all contacts of one grain: 27-cell search, history lookup, contact law,
// sums of force and torque in a fixed order. Each grain computes every pair it is part of
// itself (no atomics): results are deterministic, and the two copies of a pair's history stay
// exact negatives because every operation on them is sign-symmetric.
#pragma once
#include "tillsim/physics/contact_law.h"
#include "tillsim/physics/walls.h"
#include "tillsim/physics/grain_view.h"

namespace tillsim {

// Look up the tangential displacement stored for (slot s, partner) in the previous history.
TILLSIM_HD inline Vec3 find_history(uint32_t s, uint32_t partner, uint32_t n, int32_t max_contacts,
                                    const HistoryView& h) {
  for (int32_t k = 0; k < max_contacts; ++k) {
    const uint64_t e = uint64_t(k) * n + s;
    const uint32_t p = h.partner[e];
    if (p == kNoPartner) break;
    if (p == partner) return {h.dx[e], h.dy[e], h.dz[e]};
  }
  return {0, 0, 0};
}

struct GatherAccumulator {
  Vec3 force{0, 0, 0};
  Vec3 torque{0, 0, 0};
  uint32_t count = 0;
};

TILLSIM_HD inline void store_history(uint32_t s, GatherAccumulator& acc, uint32_t partner, Vec3 d,
                                     const GrainView& g, int32_t max_contacts) {
  if (acc.count < uint32_t(max_contacts)) {
    const uint64_t e = uint64_t(acc.count) * g.n + s;
    g.h_partner[e] = partner;
    g.h_dx[e] = d.x;
    g.h_dy[e] = d.y;
    g.h_dz[e] = d.z;
  }
  ++acc.count;
}

// Contact forces on slot s at the current positions; writes force, torque, n_contacts, wall_fz
// and the new history of slot s. `prev` is the previous history, already in slot order.
TILLSIM_HD inline void gather_contacts(uint32_t s, const GrainView& g, const HistoryView& prev, const CellGrid& grid,
                                       const SimParams& p, const WallSet& walls) {
  const Vec3 xi{g.x[s], g.y[s], g.z[s]};
  const Vec3 vi{g.vx[s], g.vy[s], g.vz[s]};
  const Vec3 wi{g.wx[s], g.wy[s], g.wz[s]};
  const Real ri = g.r[s];
  const Real dt = p.dt;
  const int32_t maxc = p.max_contacts;
  GatherAccumulator acc;
  Real wall_fz = 0;

  const int32_t cx = cell_coord(xi.x, grid.origin.x, grid.inv_size.x, grid.nx);
  const int32_t cy = cell_coord(xi.y, grid.origin.y, grid.inv_size.y, grid.ny);
  const int32_t cz = cell_coord(xi.z, grid.origin.z, grid.inv_size.z, grid.nz);
  for (int32_t oz = -1; oz <= 1; ++oz) {
    const int32_t iz = cz + oz;
    if (iz < 0 || iz >= grid.nz) continue;
    for (int32_t oy = -1; oy <= 1; ++oy) {
      int32_t iy = cy + oy;
      if (iy < 0 || iy >= grid.ny) {
        if (!grid.periodic_y) continue;
        iy = (iy + grid.ny) % grid.ny;
      }
      for (int32_t ox = -1; ox <= 1; ++ox) {
        int32_t ix = cx + ox;
        if (ix < 0 || ix >= grid.nx) {
          if (!grid.periodic_x) continue;
          ix = (ix + grid.nx) % grid.nx;
        }
        const uint32_t c = cell_index(ix, iy, iz, grid);
        const uint32_t end = g.cell_end[c];
        for (uint32_t t = g.cell_start[c]; t < end; ++t) {
          if (t == s) continue;
          const Vec3 d = min_image(Vec3{xi.x - g.x[t], xi.y - g.y[t], xi.z - g.z[t]}, grid);
          const Real rj = g.r[t];
          const Real dist2 = dot(d, d);
          const Real rsum = ri + rj;
          if (dist2 >= rsum * rsum) continue;
          const Real dist = sqrt(dist2);
          const Vec3 n = (Real(1) / dist) * d;
          const Real delta = rsum - dist;
          const Vec3 vj{g.vx[t], g.vy[t], g.vz[t]};
          const Vec3 wj{g.wx[t], g.wy[t], g.wz[t]};
          const Vec3 vc = vi - vj - cross(ri * wi + rj * wj, n);
          const uint32_t idj = g.id[t];
          const Vec3 d_old = find_history(s, idj, g.n, maxc, prev);
          const ContactOutcome o = contact_law(n, delta, contact_stiffness(p.material.E, ri, rj),
                                               ri - Real(0.5) * delta, vc, d_old, p.material, dt);
          acc.force += o.force;
          acc.torque += o.torque;
          store_history(s, acc, idj, o.delta_t, g, maxc);
        }
      }
    }
  }

  // Walls (same law, k = E pi r_i, contact point on the plane).
  for (int32_t w = 0; w < kMaxWalls; ++w) {
    const Plane& pl = walls.plane[w];
    if (!pl.active) continue;
    const Real dist = dot(xi - pl.point, pl.normal);
    const Real delta = ri - dist;
    if (delta <= Real(0)) continue;
    const Vec3 n = pl.normal;
    const Vec3 vc = vi - pl.velocity - cross(ri * wi, n);
    const uint32_t code = kWallPartnerBase + uint32_t(w);
    const Vec3 d_old = find_history(s, code, g.n, maxc, prev);
    const ContactOutcome o = contact_law(n, delta, contact_stiffness(p.material.E, ri, ri), ri - delta, vc, d_old,
                                         p.material, dt);
    acc.force += o.force;
    acc.torque += o.torque;
    if (w == kWallTop) wall_fz -= o.force.z;
    store_history(s, acc, code, o.delta_t, g, maxc);
  }

  if (acc.count < uint32_t(maxc)) g.h_partner[uint64_t(acc.count) * g.n + s] = kNoPartner;
  g.fx[s] = acc.force.x;
  g.fy[s] = acc.force.y;
  g.fz[s] = acc.force.z;
  g.tx[s] = acc.torque.x;
  g.ty[s] = acc.torque.y;
  g.tz[s] = acc.torque.z;
  g.n_contacts[s] = acc.count;
  g.wall_fz[s] = wall_fz;
}

}  // namespace tillsim
