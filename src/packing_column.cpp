#include "tillsim/packing_column.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace tillsim {

double PackingColumn::porosity() const {
  if (!(grain_volume > 0) || !(height > 0) || !(area > 0)) return std::numeric_limits<double>::quiet_NaN();
  return 1.0 - grain_volume / (area * height);
}

PackingColumn packing_column(const GrainArrays& g, const Domain& d, const TopWall& top) {
  PackingColumn c;
  double highest = -std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < g.size(); ++i) {
    const double r = double(g.radius[i]);
    c.grain_volume += 4.0 / 3.0 * M_PI * r * r * r;
    highest = std::max(highest, double(g.z[i]) + r);
  }
  const bool wall = top.mode != int32_t(TopWallMode::kNone);
  c.height = (wall ? double(top.z) : highest) - double(d.origin.z);
  c.area = double(d.length.x) * double(d.length.y);
  return c;
}

}  // namespace tillsim
