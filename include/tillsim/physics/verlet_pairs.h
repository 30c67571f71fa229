// The Verlet list's gather in two passes, each pair's contact law evaluated once for both grains.
//
// Pass 1 (verlet_pair_pass): for every pair of candidates i, j (i the one of lower id, the
// pair's owner), the contact law from both sides at once: each side's outcome (force, torque,
// new tangential displacement) into its own record. Pass 2 (verlet_gather_pass): every grain
// sums the records of its touching candidates in the list's order (ascending partner id), then
// its walls, and rewrites its history column, exactly as gather_contacts_listed does.
// Pass 2 starts after pass 1 has finished (pass 1 reads the step before's history columns, pass
// 2 rewrites them). Each record is written by one owner and read by one grain: no atomics, no
// order that depends on scheduling; on a GPU, one thread per owner grain (or pair) and then one
// per grain, two kernels.
//
// Why the bits are those of gather_contacts_listed: each side's record is computed by the
// operations gather_contacts_listed performs for that side, from that side's own inputs
// (separation x_i - x_j or x_j - x_i, relative velocity, the step before's displacement from its
// own column). Only the square roots and quotients whose inputs are sums of squares are shared:
// the two sides' vectors are exact negatives of each other in value (every operation on them is
// sign-symmetric, and the two history rows of a pair stay negatives), so their squares, and the
// sums and roots of those, are the same bits on both sides (a signed zero squares to +0 either
// way). Those are |d| (and 1/|d|, the overlap), |d_t old|, |rotated d_t| (and their ratio), |f_t|
// and, on slip, |d_t|: four or five roots and two divisions per pair instead of twice that.
#pragma once
#include "tillsim/physics/verlet_list.h"

namespace tillsim {

// One side's outcome of a pair (ContactOutcome of gather_contacts_listed for that grain).
struct PairSide {
  Vec3 force, torque, delta_t;
};

// The list's pairs and the per-entry state that replaces the history columns between builds.
// Entry k of the list (slot s, partner[k] = t) holds s's side of the pair: its history row d[k]
// (zero when the pair did not touch at the last gather), its force f[k] and torque tq[k] of this
// step, and state[k]: bit 0 touching at the last gather, bit 1 touching at the one before (the
// old row's presence, for the history capacity count). mirror[k] is the entry of the same pair in
// t's list. Slot s owns the pairs with its candidates of higher id: list entries own_begin[s] ..
// start[s + 1) (the list is in ascending id). The walls' rows: wall_d[kMaxWalls s + w] and
// wall_state (bit 0 as above).
struct VerletPairsView {
  const uint32_t* own_begin;  // n
  const uint32_t* mirror;     // one per entry
  uint8_t* state;             // one per entry
  Vec3 *d, *f, *tq;           // one per entry: m, N, N m
  uint8_t* wall_state;        // kMaxWalls per slot
  Vec3* wall_d;               // kMaxWalls per slot, m
};

// The step before's tangential displacement of grain column h for partner p: the old rows are
// those up to the first kNoPartner (BasicHistoryColumn::lookup); *found false and zero for none.
TILLSIM_HD inline Vec3 verlet_history_of(const GrainView& g, uint32_t h, uint32_t maxc, uint32_t p, bool* found) {
  const TableColumnRows rows(g, h);
  for (uint32_t m = 0; m < maxc; ++m) {
    const uint32_t q = rows.partner_at(m);
    if (q == kNoPartner) break;
    if (q == p) {
      *found = true;
      return rows.d_at(m);
    }
  }
  *found = false;
  return {0, 0, 0};
}

// After a build: slot s's entries and wall rows from its history column (the column then holds
// the rows of the last gather, in its order).
TILLSIM_HD inline void verlet_load_history(uint32_t s, const GrainView& g, const VerletListView& list,
                                           const VerletPairsView& pv, uint32_t maxc) {
  for (uint32_t k = list.start[s]; k < list.start[s + 1]; ++k) {
    bool found = false;
    pv.d[k] = verlet_history_of(g, g.h_col[s], maxc, g.id[list.partner[k]], &found);
    pv.state[k] = found ? 1 : 0;
  }
  for (uint32_t w = 0; w < uint32_t(kMaxWalls); ++w) {
    bool found = false;
    pv.wall_d[kMaxWalls * s + w] = verlet_history_of(g, g.h_col[s], maxc, kWallPartnerBase + w, &found);
    pv.wall_state[kMaxWalls * s + w] = found ? 1 : 0;
  }
}

// Slot s's history column from its entries: the rows of the last gather in its order (touching
// candidates in ascending partner id, then the walls by index), what HistoryColumn's take and put
// leave (up to max_contacts rows; a gather past that stops the run with the overflow error).
TILLSIM_HD inline void verlet_store_history(uint32_t s, const GrainView& g, const VerletListView& list,
                                            const VerletPairsView& pv, uint32_t maxc) {
  const TableColumnRows rows(g, g.h_col[s]);
  uint32_t m = 0;
  for (uint32_t k = list.start[s]; k < list.start[s + 1] && m < maxc; ++k)
    if (pv.state[k] & 1) rows.set(m++, g.id[list.partner[k]], pv.d[k]);
  for (uint32_t w = 0; w < uint32_t(kMaxWalls) && m < maxc; ++w)
    if (pv.wall_state[kMaxWalls * s + w] & 1) rows.set(m++, kWallPartnerBase + w, pv.wall_d[kMaxWalls * s + w]);
  if (m < maxc) rows.set_partner(m, kNoPartner);
}

// The per-side part of contact_law after the shared roots: the same operations in the same order.
struct PairShared {
  Real dist, inv_dist, delta, k, len_old;
};
struct PairSideIn {
  Vec3 d;       // separation from the partner to this grain (minimum image), m
  Vec3 vc;      // velocity of this grain's surface relative to the partner's at the contact, m/s
  Vec3 d_old;   // this side's history row (the step before's tangential displacement), m
  Real r;       // this grain's radius, m
};

// Both sides of a touching pair: contact_law(n, delta, k, lever, vc, d_old) for i and for j.
TILLSIM_HD inline void contact_law_both(const PairShared& sh, const PairSideIn& a, const PairSideIn& b,
                                        const Material& mat, Real dt, PairSide* oa, PairSide* ob) {
  const PairSideIn* in[2] = {&a, &b};
  PairSide* out[2] = {oa, ob};
  Vec3 n[2], t[2], vt[2], d[2], ft[2];
  Real fn[2];
  for (int q = 0; q < 2; ++q) {
    n[q] = sh.inv_dist * in[q]->d;
    const Real vn = dot(in[q]->vc, n[q]);
    fn[q] = sh.k * sh.delta - mat.gamma_n * vn;
    if (fn[q] < Real(0)) fn[q] = Real(0);
    vt[q] = in[q]->vc - vn * n[q];
    t[q] = in[q]->d_old - dot(in[q]->d_old, n[q]) * n[q];  // rotate_history
  }
  const Real len_new = norm(t[0]);  // the same bits as norm(t[1])
  const bool rotate = len_new > Real(0);
  const Real ratio = rotate ? sh.len_old / len_new : Real(0);
  for (int q = 0; q < 2; ++q) {
    const Vec3 rot = rotate ? ratio * t[q] : Vec3{0, 0, 0};
    d[q] = rot + dt * vt[q];
    ft[q] = -sh.k * d[q];
  }
  const Real ft_len = norm(ft[0]);
  const Real ft_max[2] = {mat.mu * fn[0], mat.mu * fn[1]};
  const bool slip[2] = {ft_len > ft_max[0], ft_len > ft_max[1]};
  const Real d_len = slip[0] || slip[1] ? norm(d[0]) : Real(0);  // before the slip rescales d
  for (int q = 0; q < 2; ++q) {
    if (slip[q]) {  // the force on the Coulomb cap (contact_law)
      const Real fmax = ft_max[q];
      ft[q] = (-fmax / d_len) * d[q];
      d[q] = (fmax / (sh.k * d_len)) * d[q];
    }
    const Real lever = in[q]->r - Real(0.5) * sh.delta;
    out[q]->force = fn[q] * n[q] + ft[q];
    out[q]->torque = cross(-lever * n[q], ft[q]);
    out[q]->delta_t = d[q];
  }
}

// Pass 1 for the pairs owned by slot s (its candidates of higher id): both sides' force, torque
// and new history row into their entries, the touching bits shifted.
TILLSIM_HD inline void verlet_pair_pass(uint32_t s, const GrainView& g, const VerletListView& list,
                                        const VerletPairsView& pv, const CellGrid& grid, const SimParams& p) {
  const Vec3 xi{g.x[s], g.y[s], g.z[s]};
  const Vec3 vi{g.vx[s], g.vy[s], g.vz[s]};
  const Vec3 wi{g.wx[s], g.wy[s], g.wz[s]};
  const Real ri = g.r[s];
  const uint32_t end = list.start[s + 1];
  for (uint32_t k = pv.own_begin[s]; k < end; ++k) {
    const uint32_t t = list.partner[k];
    const uint32_t m = pv.mirror[k];
    PairSideIn a, b;
    Real dist2;
    const Real rj = g.r[t];
    const Vec3 xj{g.x[t], g.y[t], g.z[t]};
    const bool touch = pair_touching(xi, ri, xj, rj, grid, &a.d, &dist2);
    const uint8_t st = uint8_t((touch ? 1 : 0) | ((pv.state[k] & 1) << 1));
    pv.state[k] = pv.state[m] = st;
    if (!touch) {  // the rows end: a later contact starts from zero
      pv.d[k] = pv.d[m] = Vec3{0, 0, 0};
      continue;
    }
    Real dist2_j;
    pair_touching(xj, rj, xi, ri, grid, &b.d, &dist2_j);  // the same dist2 bits
    const Vec3 vj{g.vx[t], g.vy[t], g.vz[t]};
    const Vec3 wj{g.wx[t], g.wy[t], g.wz[t]};
    PairShared sh;
    sh.dist = sqrt(dist2);
    sh.inv_dist = Real(1) / sh.dist;
    sh.delta = (ri + rj) - sh.dist;
    sh.k = contact_stiffness(p.material.E, ri, rj);
    a.r = ri, b.r = rj;
    a.vc = vi - vj - cross(ri * wi + rj * wj, sh.inv_dist * a.d);
    b.vc = vj - vi - cross(rj * wj + ri * wi, sh.inv_dist * b.d);
    a.d_old = pv.d[k];
    b.d_old = pv.d[m];
    sh.len_old = norm(a.d_old);
    PairSide oa, ob;
    contact_law_both(sh, a, b, p.material, p.dt, &oa, &ob);
    pv.f[k] = oa.force, pv.tq[k] = oa.torque, pv.d[k] = oa.delta_t;
    pv.f[m] = ob.force, pv.tq[m] = ob.torque, pv.d[m] = ob.delta_t;
  }
}

// Pass 2 for slot s: the sums over its touching candidates' entries (ascending partner id), then
// the walls with their rows; the outputs of gather_contacts_listed (n_contacts with the history
// capacity count of HistoryColumn: the old rows plus the contacts without one).
TILLSIM_HD inline void verlet_gather_pass(uint32_t s, const GrainView& g, const VerletListView& list,
                                          const VerletPairsView& pv, const SimParams& p, const WallSet& walls) {
  const Vec3 xi{g.x[s], g.y[s], g.z[s]};
  const Vec3 vi{g.vx[s], g.vy[s], g.vz[s]};
  const Vec3 wi{g.wx[s], g.wy[s], g.wz[s]};
  const Real ri = g.r[s];
  GatherAccumulator acc;
  Real wall_fz = 0;
  uint32_t contacts = 0, n_old = 0, n_new = 0;

  const uint32_t end = list.start[s + 1];
  for (uint32_t k = list.start[s]; k < end; ++k) {
    const uint32_t st = pv.state[k];
    n_old += (st >> 1) & 1;
    if (!(st & 1)) continue;
    ++contacts;
    n_new += (st & 2) ? 0 : 1;
    acc.force += pv.f[k];
    acc.torque += pv.tq[k];
  }

  for (int32_t w = 0; w < kMaxWalls; ++w) {
    const Plane& pl = walls.plane[w];
    const uint32_t e = uint32_t(kMaxWalls) * s + uint32_t(w);
    const uint32_t old = pv.wall_state[e] & 1;
    n_old += old;
    Real delta;
    if (!wall_touching(pl, xi, ri, &delta)) {
      pv.wall_state[e] = 0;
      pv.wall_d[e] = Vec3{0, 0, 0};
      continue;
    }
    const ContactOutcome o = evaluate_wall(pl, delta, ri, vi, wi, pv.wall_d[e], p);
    acc.force += o.force;
    acc.torque += o.torque;
    if (w == kWallTop) wall_fz -= o.force.z;
    pv.wall_state[e] = 1;
    pv.wall_d[e] = o.delta_t;
    ++contacts;
    n_new += old ? 0 : 1;
  }

  g.fx[s] = acc.force.x;
  g.fy[s] = acc.force.y;
  g.fz[s] = acc.force.z;
  g.tx[s] = acc.torque.x;
  g.ty[s] = acc.torque.y;
  g.tz[s] = acc.torque.z;
  g.n_contacts[s] = contact_count_or_overflow(contacts, n_old + n_new, p.max_contacts);
  g.wall_fz[s] = wall_fz;
}

}  // namespace tillsim
