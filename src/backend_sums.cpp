// The Backend interface's default sums over the grains: the whole state downloaded and summed on
// the host.
#include "tillsim/backend.h"

namespace tillsim {

GrainSums Backend::grain_sums(const SimParams& p) {
  State s;
  s.params = p;
  download(s);
  return tillsim::grain_sums(s);
}

}  // namespace tillsim
