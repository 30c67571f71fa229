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
    constexpr int pairs_per_group = Lanes::size / 2;
    for (int c = 0; c < q.n; c += pairs_per_group) {
      // Lane i: pair c + i / 2 seen from its owner (i even) or its partner (i odd), so the two
      // sides of a pair sit in neighbouring lanes and the partner's radius and velocities are the
      // owner's lanes exchanged. A short last group repeats its last pair (not stored).
      auto pair = [&](int i) { return std::min(c + i / 2, q.n - 1); };
      auto own = [&](int i) { return (i & 1) ? q.t[pair(i)] : q.s[pair(i)]; };
      auto entry = [&](int i) { return (i & 1) ? pv.mirror[q.k[pair(i)]] : q.k[pair(i)]; };
      const Vec3T<Lanes> d = lanes_from([&](int i) { return (i & 1) ? q.db[pair(i)] : q.da[pair(i)]; });
      const Lanes r = Lanes::from([&](int i) { return g.r[own(i)]; });
      const Vec3T<Lanes> v = lanes_from([&](int i) { return Vec3{g.vx[own(i)], g.vy[own(i)], g.vz[own(i)]}; });
      const Vec3T<Lanes> w = lanes_from([&](int i) { return Vec3{g.wx[own(i)], g.wy[own(i)], g.wz[own(i)]}; });
      const Vec3T<Lanes> d_old = lanes_from([&](int i) { return pv.d[entry(i)]; });
      const ContactOutcomeT<Lanes> o = evaluate_pair<Lanes>(d, dot(d, d), r, swap_neighbours(r), v, w,
                                                            swap_neighbours(v), swap_neighbours(w), d_old, p);
      for (int i = 0; i < Lanes::size && c + i / 2 < q.n; ++i) {
        const uint32_t k = entry(i);
        pv.f[k] = lane(o.force, i);
        pv.tq[k] = lane(o.torque, i);
        pv.d[k] = lane(o.delta_t, i);
      }
    }
  }
};

}  // namespace tillsim
