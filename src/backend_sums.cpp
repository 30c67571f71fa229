// The Backend interface's default sums over the grains: the whole state downloaded into the run's
// state and summed on the host.
#include "tillsim/backend.h"

namespace tillsim {

GrainSums Backend::grain_sums(State& s) {
  download(s);
  return tillsim::grain_sums(s);
}

}  // namespace tillsim
