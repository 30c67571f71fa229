#include "tillsim/state.h"

namespace tillsim {

void GrainArrays::resize(size_t n) {
  for (auto* a : {&x, &y, &z, &radius, &vx, &vy, &vz, &wx, &wy, &wz, &ax, &ay, &az, &fx, &fy, &fz, &tx, &ty, &tz})
    a->resize(n, Real(0));
  flags.resize(n, 0);
  n_contacts.resize(n, 0);
}

}  // namespace tillsim
