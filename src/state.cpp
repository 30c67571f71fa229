#include "tillsim/state.h"

#include <type_traits>

namespace tillsim {

void GrainArrays::resize(size_t n) {
  for_each_grain_field(
      *this, [n](const GrainFieldInfo&, auto& a) { a.resize(n, typename std::decay_t<decltype(a)>::value_type(0)); });
}

}  // namespace tillsim
