// Per-grain gather of all contacts of one grain: 27-cell search, history lookup, contact law,
// sums of force and torque in a fixed order. Each grain computes every pair it is part of
// itself (no atomics): results are deterministic, and the two copies of a pair's history stay
// exact negatives because every operation on them is sign-symmetric.
#pragma once
#include "tillsim/physics/contact_law.h"
#include "tillsim/physics/walls.h"
#include "tillsim/physics/grain_view.h"
#include "tillsim/physics/history_column.h"
#include "tillsim/physics/neighbour_walk.h"

namespace tillsim {

struct GatherAccumulator {
  Vec3 force{0, 0, 0};
  Vec3 torque{0, 0, 0};
};

// Separation d (minimum image, from partner j to grain i) and its square; true when the two
// grains overlap. (A NaN distance counts as overlapping, so that a diverged state shows.)
TILLSIM_HD inline bool pair_touching(Vec3 xi, Real ri, Vec3 xj, Real rj, const CellGrid& grid, Vec3* d, Real* dist2) {
  *d = min_image(Vec3{xi.x - xj.x, xi.y - xj.y, xi.z - xj.z}, grid);
  *dist2 = dot(*d, *d);
  const Real rsum = ri + rj;
  return !(*dist2 >= rsum * rsum);
}

// Contact of grain i (radius ri, velocity vi, angular velocity wi) with grain j at separation d
// (dist2 = |d|^2, from pair_touching), with the tangential history d_old of the step before.
// For a number type T as contact_law (Real unless named: a lane type evaluates several contacts).
template <class T = Real>
TILLSIM_HD inline ContactOutcomeT<T> evaluate_pair(NoDeduceT<Vec3T<T>> d, NoDeduceT<T> dist2, NoDeduceT<T> ri,
                                                   NoDeduceT<T> rj, NoDeduceT<Vec3T<T>> vi, NoDeduceT<Vec3T<T>> wi,
                                                   NoDeduceT<Vec3T<T>> vj, NoDeduceT<Vec3T<T>> wj,
                                                   NoDeduceT<Vec3T<T>> d_old, const SimParams& p) {
  const T rsum = ri + rj;
  const T dist = sqrt(dist2);
  const Vec3T<T> n = (Real(1) / dist) * d;
  const T delta = rsum - dist;
  const Vec3T<T> vc = vi - vj - cross(ri * wi + rj * wj, n);
  return contact_law<T>(n, delta, contact_stiffness<T>(p.material.E, ri, rj), ri - Real(0.5) * delta, vc, d_old,
                        p.material, p.dt);
}

// Overlap *delta (m) of grain i with plane pl; true when the plane is active and they touch.
TILLSIM_HD inline bool wall_touching(const Plane& pl, Vec3 xi, Real ri, Real* delta) {
  if (!pl.active) return false;
  const Real dist = dot(xi - pl.point, pl.normal);
  *delta = ri - dist;
  return !(*delta <= Real(0));
}

// Contact of grain i with plane pl (same law, k = E pi r_i, contact point on the plane, the
// plane's Coulomb coefficient).
TILLSIM_HD inline ContactOutcome evaluate_wall(const Plane& pl, Real delta, Real ri, Vec3 vi, Vec3 wi, Vec3 d_old,
                                               const SimParams& p) {
  const Vec3 n = pl.normal;
  const Vec3 vc = vi - pl.velocity - cross(ri * wi, n);
  Material mat = p.material;
  mat.mu = pl.mu;
  return contact_law(n, delta, contact_stiffness(p.material.E, ri, ri), ri - delta, vc, d_old, mat, p.dt);
}

// Slot s's contact outputs: the force and torque sums, the contact count (n_contacts, or the
// overflow count) and its part of the top wall's force.
TILLSIM_HD inline void store_contact_sums(uint32_t s, const GrainView& g, const GatherAccumulator& acc, Real wall_fz,
                                          uint32_t n_contacts) {
  g.fx[s] = acc.force.x;
  g.fy[s] = acc.force.y;
  g.fz[s] = acc.force.z;
  g.tx[s] = acc.torque.x;
  g.ty[s] = acc.torque.y;
  g.tz[s] = acc.torque.z;
  g.n_contacts[s] = n_contacts;
  g.wall_fz[s] = wall_fz;
}

// One grain's gather over its history column, whatever yields its candidates (the 27-cell walk,
// the Verlet list): its own values, the column and the sums. Each candidate goes through
// candidate(), then walls() and store() once, so every search sums the same terms the same way.
struct GrainGather {
  uint32_t s;
  Vec3 xi, vi, wi;
  Real ri;
  HistoryColumn hist;
  GatherAccumulator acc;
  Real wall_fz = 0;  // N: this grain's push on the top wall (+z up)

  TILLSIM_HD GrainGather(uint32_t slot, const GrainView& g, int32_t max_contacts)
      : s(slot),
        xi{g.x[slot], g.y[slot], g.z[slot]},
        vi{g.vx[slot], g.vy[slot], g.vz[slot]},
        wi{g.wx[slot], g.wy[slot], g.wz[slot]},
        ri(g.r[slot]),
        hist(g, g.h_col[slot], max_contacts) {}

  // Candidate slot t: the pair's force and torque when the two touch, its history row kept.
  TILLSIM_HD void candidate(uint32_t t, const GrainView& g, const CellGrid& grid, const SimParams& p) {
    Vec3 d;
    Real dist2;
    const Real rj = g.r[t];
    if (!pair_touching(xi, ri, Vec3{g.x[t], g.y[t], g.z[t]}, rj, grid, &d, &dist2)) return;
    const Vec3 vj{g.vx[t], g.vy[t], g.vz[t]};
    const Vec3 wj{g.wx[t], g.wy[t], g.wz[t]};
    const uint32_t idj = g.id[t];
    const Vec3 d_old = hist.take(idj);
    const ContactOutcome o = evaluate_pair(d, dist2, ri, rj, vi, wi, vj, wj, d_old, p);
    acc.force += o.force;
    acc.torque += o.torque;
    hist.put(idj, o.delta_t);
  }

  // The walls, by index.
  TILLSIM_HD void walls(const WallSet& walls, const SimParams& p) {
    for (int32_t w = 0; w < kMaxWalls; ++w) {
      const Plane& pl = walls.plane[w];
      Real delta;
      if (!wall_touching(pl, xi, ri, &delta)) continue;
      const uint32_t code = kWallPartnerBase + uint32_t(w);
      const Vec3 d_old = hist.take(code);
      const ContactOutcome o = evaluate_wall(pl, delta, ri, vi, wi, d_old, p);
      acc.force += o.force;
      acc.torque += o.torque;
      if (w == kWallTop) wall_fz -= o.force.z;
      hist.put(code, o.delta_t);
    }
  }

  // Closes the history column and writes the outputs of slot s.
  TILLSIM_HD void store(const GrainView& g, const SimParams& p) {
    hist.close();
    store_contact_sums(s, g, acc, wall_fz, contact_count_or_overflow(hist.contacts, hist.needed(), p.max_contacts));
  }
};

// Contact forces on slot s at the current positions; writes force, torque, n_contacts, wall_fz
// and updates the history of slot s in place (its column h_col[s], HistoryColumn).
// Order of the sums: the 27 cells in neighbour_cell order, slots ascending within a cell, then
// the walls by index. The CUDA multi-lane gather (cuda/gather_lanes.cu) keeps this order.
TILLSIM_HD inline void gather_contacts(uint32_t s, const GrainView& g, const CellGrid& grid, const SimParams& p,
                                       const WallSet& walls) {
  GrainGather gg(s, g, p.max_contacts);
  const int32_t cx = cell_coord(gg.xi.x, grid.origin.x, grid.inv_size.x, grid.nx);
  const int32_t cy = cell_coord(gg.xi.y, grid.origin.y, grid.inv_size.y, grid.ny);
  const int32_t cz = cell_coord(gg.xi.z, grid.origin.z, grid.inv_size.z, grid.nz);
  for (int32_t nc = 0; nc < kNeighbourCells; ++nc) {
    uint32_t c = 0;
    if (!neighbour_cell(nc, cx, cy, cz, grid, &c)) continue;
    const uint32_t end = g.cell_end[c];
    for (uint32_t t = g.cell_start[c]; t < end; ++t)
      if (t != s) gg.candidate(t, g, grid, p);
  }
  gg.walls(walls, p);
  gg.store(g, p);
}

}  // namespace tillsim
