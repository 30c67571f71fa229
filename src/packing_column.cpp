#include "tillsim/packing_column.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "tillsim/exact_sum.h"

namespace tillsim {

double PackingColumn::porosity() const {
  if (!(grain_volume > 0) || !(height > 0) || !(area > 0)) return std::numeric_limits<double>::quiet_NaN();
  return 1.0 - grain_volume / (area * height);
}

PackingColumn packing_column(const GrainArrays& g, const Domain& d, const TopWall& top) {
  ExactSum volume;
  double highest = -std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < g.size(); ++i) {
    const double r = double(g.radius[i]);
    volume.add(sphere_volume(r));
    highest = std::max(highest, double(g.z[i]) + r);
  }
  return packing_column(volume.value(), highest, d, top);
}

PackingColumn packing_column(double grain_volume, double highest, const Domain& d, const TopWall& top) {
  PackingColumn c;
  c.grain_volume = grain_volume;
  const bool wall = top.mode != int32_t(TopWallMode::kNone);
  c.height = (wall ? double(top.z) : highest) - double(d.origin.z);
  c.area = double(d.length.x) * double(d.length.y);
  return c;
}

}  // namespace tillsim
