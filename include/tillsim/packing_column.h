// The packing as one column: the grains' volume and the height from the domain's bottom to the
// top wall (when active) or else to the highest grain top. Its porosity is the bulk figure that
// `tillsim info`, the run log and the fluid's derived numbers report.
#pragma once
#include <cmath>

#include "tillsim/state.h"

namespace tillsim {

struct PackingColumn {
  double grain_volume = 0;  // m^3, sum of 4/3 pi r^3
  double height = 0;        // m, from domain.origin.z
  double area = 0;          // m^2, the domain's x-y cross-section
  // 1 - V_grains / (area height); NaN for no grains or a column of no height.
  double porosity() const;
};

// `top`: the wall as it is now (a backend's status during a run, params.top in a file). The
// grains' volume is their exact sum (ExactSum), rounded once.
PackingColumn packing_column(const GrainArrays& g, const Domain& d, const TopWall& top);
// The same from the grains' volume (m^3) and their highest top z + r (m; -inf for none).
PackingColumn packing_column(double grain_volume, double highest, const Domain& d, const TopWall& top);

// 4/3 pi r^3, m^3 (r in m).
inline double sphere_volume(double r) { return 4.0 / 3.0 * M_PI * r * r * r; }

}  // namespace tillsim
