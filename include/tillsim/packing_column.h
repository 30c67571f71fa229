// The packing as one column: the grains' volume and the height from the domain's bottom to the
// top wall (when active) or else to the highest grain top. Its porosity is the bulk figure that
// `tillsim info`, the run log and the fluid's derived numbers report.
#pragma once
#include "tillsim/state.h"

namespace tillsim {

struct PackingColumn {
  double grain_volume = 0;  // m^3, sum of 4/3 pi r^3
  double height = 0;        // m, from domain.origin.z
  double area = 0;          // m^2, the domain's x-y cross-section
  // 1 - V_grains / (area height); NaN for no grains or a column of no height.
  double porosity() const;
};

// `top`: the wall as it is now (a backend's status during a run, params.top in a file).
PackingColumn packing_column(const GrainArrays& g, const Domain& d, const TopWall& top);

}  // namespace tillsim
