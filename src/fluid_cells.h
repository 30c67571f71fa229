// The CPU's per-cell arrays of the pore-pressure solve, indexed as on the whole grid, and their
// FluidView: one set, used by the CPU backend and by each rank of a decomposed run.
#pragma once

#include <vector>

#include "tillsim/fluid.h"
#include "tillsim/physics/fluid.h"

namespace tillsim {

struct FluidCells {
  std::vector<Real> p, p_next, p_old, phi, dphi_dt, k, vx, vy, vz, src, gx, gy, gz;
  std::vector<Real> face_x, face_y, face_z, b, inv_diag;  // the rows of the current fluid step

  // The staged state of a file (stage_fluid_arrays) and zeroed work arrays of n_cells.
  void take(FluidArrays staged, size_t n_cells) {
    p = std::move(staged.p), phi = std::move(staged.phi), dphi_dt = std::move(staged.dphi_dt);
    k = std::move(staged.k), vx = std::move(staged.vx), vy = std::move(staged.vy), vz = std::move(staged.vz);
    for (auto* a : {&p_next, &p_old, &src, &gx, &gy, &gz, &face_x, &face_y, &face_z, &b, &inv_diag})
      a->assign(n_cells, 0);
  }

  FluidView view(uint32_t n_cells) {
    FluidView f;
    f.n_cells = n_cells;
    f.p = p.data(), f.p_next = p_next.data(), f.p_old = p_old.data();
    f.phi = phi.data(), f.dphi_dt = dphi_dt.data(), f.k = k.data();
    f.vx = vx.data(), f.vy = vy.data(), f.vz = vz.data();
    f.src = src.data();
    f.gx = gx.data(), f.gy = gy.data(), f.gz = gz.data();
    f.face_x = face_x.data(), f.face_y = face_y.data(), f.face_z = face_z.data(), f.b = b.data();
    f.inv_diag = inv_diag.data();
    return f;
  }
};

}  // namespace tillsim
