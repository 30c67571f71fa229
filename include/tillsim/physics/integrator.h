// Second-order explicit integration of eqs. 3-4: velocity Verlet in kick-drift-kick form.
//   v(t+dt/2) = v(t) + dt/2 a(t);  x(t+dt) = x(t) + dt v(t+dt/2);  forces at x(t+dt);
//   v(t+dt)   = v(t+dt/2) + dt/2 a(t+dt).
// Energy of an elastic collision is conserved to O(dt^2). Contact tangential increments use the
// half-step velocities, which are the velocities over the interval [t, t+dt].
#pragma once
#include "tillsim/physics/cell_grid.h"
#include "tillsim/physics/grain_view.h"

namespace tillsim {

TILLSIM_HD inline Real grain_mass(Real r, Real rho) { return Real(4) / Real(3) * kPi * r * r * r * rho; }
TILLSIM_HD inline Real grain_inertia(Real r, Real rho) { return Real(0.4) * grain_mass(r, rho) * r * r; }

// v_x of a DRIVEN grain at y: piecewise linear in the table, constant beyond its ends. m/s
TILLSIM_HD inline Real profile_vx(const VelocityProfile& p, Real y) {
  if (p.n <= 0) return 0;
  if (y <= p.y[0]) return p.vx[0];
  for (int32_t k = 1; k < p.n; ++k) {
    if (y <= p.y[k]) {
      const Real s = (y - p.y[k - 1]) / (p.y[k] - p.y[k - 1]);
      return p.vx[k - 1] + s * (p.vx[k] - p.vx[k - 1]);
    }
  }
  return p.vx[p.n - 1];
}

// Impose the kinematic constraints of FIXED and DRIVEN grains on slot s.
TILLSIM_HD inline void apply_constraints(uint32_t s, const GrainView& g, const SimParams& p) {
  const uint32_t f = g.flags[s];
  if (f & kFlagFixed) {
    g.vx[s] = g.vy[s] = g.vz[s] = 0;
    g.wx[s] = g.wy[s] = g.wz[s] = 0;
  } else if (f & kFlagDriven) {
    g.vx[s] = profile_vx(p.profile, g.y[s]);
    g.vy[s] = 0;
    g.wx[s] = g.wy[s] = g.wz[s] = 0;
  }
}

// v += h * (F/m + g), w += h * T/I for slot s (the z-velocity of DRIVEN grains stays free).
TILLSIM_HD inline void half_kick(uint32_t s, const GrainView& g, const SimParams& p, Real h) {
  const Real m = grain_mass(g.r[s], p.material.rho_s);
  const Real I = grain_inertia(g.r[s], p.material.rho_s);
  g.vx[s] += h * (g.fx[s] / m + p.gravity.x);
  g.vy[s] += h * (g.fy[s] / m + p.gravity.y);
  g.vz[s] += h * (g.fz[s] / m + p.gravity.z);
  g.wx[s] += h * g.tx[s] / I;
  g.wy[s] += h * g.ty[s] / I;
  g.wz[s] += h * g.tz[s] / I;
  apply_constraints(s, g, p);
}

// First half of a step for slot s: half kick with the old forces, then drift (positions wrapped).
TILLSIM_HD inline void kick_drift(uint32_t s, const GrainView& g, const SimParams& p) {
  const Real dt = p.dt;
  half_kick(s, g, p, Real(0.5) * dt);
  const Domain& d = p.domain;
  g.x[s] = wrap_coord(g.x[s] + dt * g.vx[s], d.origin.x, d.length.x, d.periodic_x);
  g.y[s] = wrap_coord(g.y[s] + dt * g.vy[s], d.origin.y, d.length.y, d.periodic_y);
  g.z[s] += dt * g.vz[s];
  g.ax[s] += dt * g.wx[s];
  g.ay[s] += dt * g.wy[s];
  g.az[s] += dt * g.wz[s];
}

// Second half of a step for slot s: half kick with the new forces.
TILLSIM_HD inline void finish_kick(uint32_t s, const GrainView& g, const SimParams& p) {
  half_kick(s, g, p, Real(0.5) * p.dt);
}

}  // namespace tillsim
