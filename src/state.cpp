#include "tillsim/state.h"

#include <algorithm>
#include <type_traits>

namespace tillsim {

void GrainArrays::resize(size_t n) {
  for_each_grain_field(
      *this, [n](const GrainFieldInfo&, auto& a) { a.resize(n, typename std::decay_t<decltype(a)>::value_type(0)); });
}

Real largest_radius(const State& s) {
  Real r_max = 0;
  for (Real r : s.grains.radius) r_max = std::max(r_max, r);
  return r_max;
}

}  // namespace tillsim
