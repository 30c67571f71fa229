// The contact law of the seed paper, eqs. 1, 2 and 4: linear elastic normal spring, tangential
// spring with Coulomb cap and history, torque from the tangential force.
#pragma once
#include "tillsim/params.h"

namespace tillsim {

// Stiffness of a grain pair (eq. 1), N/m. A wall contact uses r_j = r_i (k = E pi r_i).
TILLSIM_HD inline Real contact_stiffness(Real E, Real ri, Real rj) { return E * kPi * (ri + rj) / Real(2); }

// Rotate a tangential displacement into the plane normal to n, keeping its length
// ("corrected for contact rotation", paper eq. 2). m.
TILLSIM_HD inline Vec3 rotate_history(Vec3 delta_t_old, Vec3 n) {
  const Real len_old = norm(delta_t_old);
  Vec3 t = delta_t_old - dot(delta_t_old, n) * n;
  const Real len_new = norm(t);
  if (len_new > Real(0)) return (len_old / len_new) * t;
  return {0, 0, 0};
}

struct ContactOutcome {
  Vec3 force;    // total contact force on grain i, N
  Vec3 torque;   // torque on grain i about its centre, N m
  Vec3 delta_t;  // updated tangential displacement, m
};

// One contact seen from grain i.
//  n        unit normal pointing from the partner to i
//  delta    overlap (> 0), m
//  k        stiffness, N/m (normal and tangential)
//  lever    distance from i's centre to the contact point, m
//  vc       velocity of i's surface relative to the partner's at the contact, m/s
//  delta_t_old  tangential displacement carried from the last step (zero for a new contact), m
TILLSIM_HD inline ContactOutcome contact_law(Vec3 n, Real delta, Real k, Real lever, Vec3 vc, Vec3 delta_t_old,
                                             const Material& mat, Real dt) {
  // Normal force; the optional viscous term can never make the contact attractive.
  const Real vn = dot(vc, n);
  Real fn = k * delta - mat.gamma_n * vn;
  if (fn < Real(0)) fn = Real(0);

  // Tangential history: rotate, then accumulate the tangential relative displacement.
  const Vec3 vt = vc - vn * n;
  Vec3 d = rotate_history(delta_t_old, n) + dt * vt;
  Vec3 ft = -k * d;
  const Real ft_len = norm(ft);
  const Real ft_max = mat.mu * fn;
  if (ft_len > ft_max) {
    // Slip: the force sits on the Coulomb cap and the spring does not stretch further (eq. 2).
    const Real d_len = norm(d);
    ft = (-ft_max / d_len) * d;
    d = (ft_max / (k * d_len)) * d;
  }
  ContactOutcome out;
  out.force = fn * n + ft;
  out.torque = cross(-lever * n, ft);  // eq. 4: lever arm from i's centre to the contact point
  out.delta_t = d;
  return out;
}

}  // namespace tillsim
