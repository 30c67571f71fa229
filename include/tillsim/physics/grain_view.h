// Raw pointers to the grain arrays of a backend, in the backend's (cell-sorted) order.
// The same struct is filled with host pointers by the CPU backend and device pointers by CUDA.
#pragma once
#include "tillsim/physics/cell_grid.h"

namespace tillsim {

struct GrainView {
  uint32_t n = 0;            // grains
  Real *x, *y, *z, *r;       // position (m), radius (m)
  Real *vx, *vy, *vz;        // velocity, m/s
  Real *wx, *wy, *wz;        // angular velocity, rad/s
  Real *ax, *ay, *az;        // angular position, rad
  Real *fx, *fy, *fz;        // force, N
  Real *tx, *ty, *tz;        // torque, N m
  uint32_t* flags;           // GrainFlag bits
  uint32_t* id;              // original id of the grain in this slot
  uint32_t* n_contacts;      // contacts found at the last contact stage (may exceed max_contacts)
  Real* wall_fz;             // z-force this grain exerts on the top wall, N
  // Contact history, slot-major: entry k of slot s is at k * n + s. Unused entries after the
  // last contact hold kNoPartner.
  uint32_t* h_partner;
  Real *h_dx, *h_dy, *h_dz;
  // Cell list: grains of cell c occupy slots [cell_start[c], cell_end[c]).
  const uint32_t* cell_start;
  const uint32_t* cell_end;
};

// The history table of the step before, read while the new one is written.
struct HistoryView {
  const uint32_t* partner;
  const Real *dx, *dy, *dz;
};

}  // namespace tillsim
