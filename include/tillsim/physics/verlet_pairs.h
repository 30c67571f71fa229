// The Verlet list's gather in two passes, each pair's contact law evaluated once for both grains,
// and the list's entries holding the contact history between builds.
//
// Pass 1 (verlet_pair_pass): for every pair of candidates i, j (i the one of lower id, the pair's
// owner, so the split is a function of the state, not of the slots), the touching test once and,
// for a touching pair, evaluate_pair from each side: each side's force, torque and new tangential
// displacement into that side's list entry (the owner's entry and its mirror in j's list). Pass 2
// (verlet_gather_pass): every grain sums its touching entries in list order (ascending partner
// id), then its walls: the sums of gather_contacts_listed, term for term, so the same bits.
// Pass 2 starts after pass 1 has finished. Every entry is written by its pair's owner alone and
// read by its grain alone: no atomics and no order that depends on scheduling. On a GPU: one
// kernel with a thread per owner grain (or per pair), then one with a thread per grain.
//
// The history: between builds each entry holds its side's row (zero when the pair did not touch
// at the last gather), with two touching bits for HistoryColumn's capacity count, and each grain's
// walls their rows. After a build the entries are read from the history columns
// (verlet_load_history); before a sort or a download the columns are written from them
// (verlet_store_history) in the order HistoryColumn leaves them. So the columns' scans leave the
// step.
#pragma once
#include "tillsim/physics/verlet_list.h"

namespace tillsim {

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

// A batch of touching pairs for pass 1: lane l is the pair of list entry k[l] (slot s[l], partner
// t[l] = list.partner[k[l]]) with separations da (from t to s) and db (from s to t), m. The CPU
// backend evaluates a batch's sides together (src/cpu_pair_batch.h: evaluate_pair with a lane
// type, a side per lane); each side's result is the same whatever the batch.
template <int B>
struct PairBatch {
  int n = 0;
  uint32_t k[B], s[B], t[B];
  Vec3 da[B], db[B];
};

// Both sides of lane l: evaluate_pair from each grain, as gather_contacts_listed evaluates it (so
// the same bits), written to the sides' entries.
template <int B>
TILLSIM_HD inline void verlet_pair_lane(const PairBatch<B>& q, int l, const GrainView& g, const VerletPairsView& pv,
                                        const SimParams& p) {
  const uint32_t s = q.s[l], t = q.t[l], ka = q.k[l], kb = pv.mirror[ka];
  const Real ri = g.r[s], rj = g.r[t];
  const Vec3 vi{g.vx[s], g.vy[s], g.vz[s]}, wi{g.wx[s], g.wy[s], g.wz[s]};
  const Vec3 vj{g.vx[t], g.vy[t], g.vz[t]}, wj{g.wx[t], g.wy[t], g.wz[t]};
  const Vec3 da = q.da[l], db = q.db[l];
  const ContactOutcome a = evaluate_pair(da, dot(da, da), ri, rj, vi, wi, vj, wj, pv.d[ka], p);
  const ContactOutcome b = evaluate_pair(db, dot(db, db), rj, ri, vj, wj, vi, wi, pv.d[kb], p);
  pv.f[ka] = a.force, pv.tq[ka] = a.torque, pv.d[ka] = a.delta_t;
  pv.f[kb] = b.force, pv.tq[kb] = b.torque, pv.d[kb] = b.delta_t;
}

// The batch's pairs one after another, evaluate_pair with Real (a GPU thread's way).
struct VerletPairLanes {
  template <int B>
  TILLSIM_HD void operator()(const PairBatch<B>& q, const GrainView& g, const VerletPairsView& pv,
                             const SimParams& p) const {
    for (int l = 0; l < q.n; ++l) verlet_pair_lane(q, l, g, pv, p);
  }
};

// Pass 1 for the slots s0 .. s1: the touching test and the touching bits of every pair they own
// (their candidates of higher id), the rows of pairs that no longer touch set to zero (a later
// contact starts from zero), and the contact law of the touching ones in batches of B.
template <int B, class Eval>
TILLSIM_HD inline void verlet_pair_pass(uint32_t s0, uint32_t s1, const GrainView& g, const VerletListView& list,
                                        const VerletPairsView& pv, const CellGrid& grid, const SimParams& p,
                                        const Eval& eval) {
  PairBatch<B> q;
  for (uint32_t s = s0; s < s1; ++s) {
    const Vec3 xi{g.x[s], g.y[s], g.z[s]};
    const Real ri = g.r[s];
    const uint32_t end = list.start[s + 1];
    for (uint32_t k = pv.own_begin[s]; k < end; ++k) {
      const uint32_t t = list.partner[k];
      const uint32_t m = pv.mirror[k];
      const Real rj = g.r[t];
      const Vec3 xj{g.x[t], g.y[t], g.z[t]};
      Vec3 da, db;
      Real dist2;
      const bool touch = pair_touching(xi, ri, xj, rj, grid, &da, &dist2);
      const uint8_t st = uint8_t((touch ? 1 : 0) | ((pv.state[k] & 1) << 1));
      pv.state[k] = pv.state[m] = st;
      if (!touch) {
        pv.d[k] = pv.d[m] = Vec3{0, 0, 0};
        continue;
      }
      pair_touching(xj, rj, xi, ri, grid, &db, &dist2);  // touching too: the same |d|^2 bits
      const int l = q.n++;
      q.k[l] = k, q.s[l] = s, q.t[l] = t, q.da[l] = da, q.db[l] = db;
      if (q.n == B) {
        eval(q, g, pv, p);
        q.n = 0;
      }
    }
  }
  if (q.n > 0) eval(q, g, pv, p);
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
      if (old) pv.wall_state[e] = 0, pv.wall_d[e] = Vec3{0, 0, 0};  // the row ends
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

  store_contact_sums(s, g, acc, wall_fz, contact_count_or_overflow(contacts, n_old + n_new, p.max_contacts));
}

}  // namespace tillsim
