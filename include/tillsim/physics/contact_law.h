// The contact law of the seed paper, eqs. 1, 2 and 4: linear elastic normal spring, tangential
// spring with Coulomb cap and history, torque from the tangential force.
//
// Written once for a number type T (real.h's Vec3T): T = Real evaluates one contact (the GPU
// thread, the per-grain gathers; the default, so callers name no type), a lane type several
// contacts at once with the same element-wise IEEE operations in the same order (the CPU
// backend's pair pass, src/cpu_lanes.h), so every lane gets the bits of the Real evaluation of
// its contact. The branches are any_lane / lane_select on the same conditions.
#pragma once
#include "tillsim/params.h"

namespace tillsim {

// Stiffness of a grain pair (eq. 1), N/m. A wall contact uses r_j = r_i (k = E pi r_i).
template <class T = Real>
TILLSIM_HD inline T contact_stiffness(Real E, NoDeduceT<T> ri, NoDeduceT<T> rj) {
  return E * kPi * (ri + rj) / Real(2);
}

// Rotate a tangential displacement into the plane normal to n, keeping its length
// ("corrected for contact rotation", paper eq. 2); zero when nothing is left in that plane. m.
template <class T = Real>
TILLSIM_HD inline Vec3T<T> rotate_history(NoDeduceT<Vec3T<T>> delta_t_old, NoDeduceT<Vec3T<T>> n) {
  const T len_old = norm(delta_t_old);
  const Vec3T<T> t = delta_t_old - dot(delta_t_old, n) * n;
  const T len_new = norm(t);
  const Vec3T<T> zero{T(Real(0)), T(Real(0)), T(Real(0))};
  const auto rotate = len_new > Real(0);
  if (any_lane(rotate)) return lane_select(rotate, (len_old / len_new) * t, zero);
  return zero;
}

template <class T>
struct ContactOutcomeT {
  Vec3T<T> force;    // total contact force on grain i, N
  Vec3T<T> torque;   // torque on grain i about its centre, N m
  Vec3T<T> delta_t;  // updated tangential displacement, m
};
using ContactOutcome = ContactOutcomeT<Real>;

// One contact seen from grain i.
//  n        unit normal pointing from the partner to i
//  delta    overlap (> 0), m
//  k        stiffness, N/m (normal and tangential)
//  lever    distance from i's centre to the contact point, m
//  vc       velocity of i's surface relative to the partner's at the contact, m/s
//  delta_t_old  tangential displacement carried from the last step (zero for a new contact), m
template <class T = Real>
TILLSIM_HD inline ContactOutcomeT<T> contact_law(NoDeduceT<Vec3T<T>> n, NoDeduceT<T> delta, NoDeduceT<T> k,
                                                 NoDeduceT<T> lever, NoDeduceT<Vec3T<T>> vc,
                                                 NoDeduceT<Vec3T<T>> delta_t_old, const Material& mat, Real dt) {
  // Normal force; the optional viscous term can never make the contact attractive.
  const T vn = dot(vc, n);
  T fn = k * delta - mat.gamma_n * vn;
  fn = lane_select(fn < Real(0), T(Real(0)), fn);

  // Tangential history: rotate, then accumulate the tangential relative displacement.
  const Vec3T<T> vt = vc - vn * n;
  Vec3T<T> d = rotate_history<T>(delta_t_old, n) + dt * vt;
  Vec3T<T> ft = -k * d;
  const T ft_len = norm(ft);
  const T ft_max = mat.mu * fn;
  const auto slip = ft_len > ft_max;
  if (any_lane(slip)) {
    // Slip: the force sits on the Coulomb cap and the spring does not stretch further (eq. 2).
    const T d_len = norm(d);
    ft = lane_select(slip, (-ft_max / d_len) * d, ft);
    d = lane_select(slip, (ft_max / (k * d_len)) * d, d);
  }
  ContactOutcomeT<T> out;
  out.force = fn * n + ft;
  out.torque = cross(-lever * n, ft);  // eq. 4: lever arm from i's centre to the contact point
  out.delta_t = d;
  return out;
}

}  // namespace tillsim
