// The CPU backend's evaluation of a batch of Verlet pairs (verlet_pairs.h, pass 1): the batch's
// contact sides, two per pair (its owner's, then its partner's), go through evaluate_pair in
// groups of Lanes::size, one side per lane (cpu_lanes.h). It is the contact law's one text,
// instantiated with the lane type: each side gets the bits of verlet_pair_lane's Real
// evaluation (the test ContactLanes.* holds the two instantiations to the same bits).
#pragma once
#include <algorithm>

#include "cpu_lanes.h"
#include "tillsim/physics/verlet_pairs.h"

namespace tillsim {

// pass 1's batch evaluation on the CPU (verlet_pair_pass's Eval).
struct CpuPairBatch {
  template <int B>
  void operator()(const PairBatch<B>& q, const GrainView& g, const VerletPairsView& pv, const SimParams& p) const {
    // Side e of the batch: pair e / 2 seen from its owner (e even) or its partner (e odd): the
    // grain `own[e]`, its partner `other[e]`, its list entry, its separation (from the partner).
    const int sides = 2 * q.n;
    uint32_t own[2 * B], other[2 * B], entry[2 * B];
    Vec3 sep[2 * B];
    for (int l = 0; l < q.n; ++l) {
      own[2 * l] = other[2 * l + 1] = q.s[l];
      own[2 * l + 1] = other[2 * l] = q.t[l];
      entry[2 * l] = q.k[l];
      entry[2 * l + 1] = pv.mirror[q.k[l]];
      sep[2 * l] = q.da[l];
      sep[2 * l + 1] = q.db[l];
    }
    for (int c = 0; c < sides; c += Lanes::size) {
      // A short last group repeats its last side in the lanes past the end (not stored).
      auto e = [&](int i) { return std::min(c + i, sides - 1); };
      auto v_of = [&](uint32_t s) { return Vec3{g.vx[s], g.vy[s], g.vz[s]}; };
      auto w_of = [&](uint32_t s) { return Vec3{g.wx[s], g.wy[s], g.wz[s]}; };
      const Vec3T<Lanes> d = lanes_from([&](int i) { return sep[e(i)]; });
      const ContactOutcomeT<Lanes> o = evaluate_pair<Lanes>(
          d, dot(d, d), Lanes::from([&](int i) { return g.r[own[e(i)]]; }),
          Lanes::from([&](int i) { return g.r[other[e(i)]]; }), lanes_from([&](int i) { return v_of(own[e(i)]); }),
          lanes_from([&](int i) { return w_of(own[e(i)]); }), lanes_from([&](int i) { return v_of(other[e(i)]); }),
          lanes_from([&](int i) { return w_of(other[e(i)]); }), lanes_from([&](int i) { return pv.d[entry[e(i)]]; }),
          p);
      for (int i = 0; i < Lanes::size && c + i < sides; ++i) {
        const uint32_t k = entry[c + i];
        pv.f[k] = lane(o.force, i);
        pv.tq[k] = lane(o.torque, i);
        pv.d[k] = lane(o.delta_t, i);
      }
    }
  }
};

}  // namespace tillsim
