// A build without MPI: one rank, and no decomposed backend.
#include "mpi/decomposed.h"
#include "mpi/launch.h"
#include "tillsim/error.h"

namespace tillsim {

// No MPI: a start as several processes is refused (main reports refusal()); rank 0 of them says so.
MpiSession::MpiSession(int*, char***) {
  const Launch l = launch_from_environment();
  refusal_ = l.by_launcher ? refusal_without_mpi(l) : refusal_without_pmi(l, false);
  if (!refusal_.empty()) rank_ = l.rank;
}
MpiSession::~MpiSession() = default;
void MpiSession::release_workers() { released_ = active_; }  // (one rank: nobody to release)

std::unique_ptr<Backend> make_decomposed_backend(const BackendOptions&) {
  throw RunError("this tillsim was built without MPI: install libopenmpi-dev and rebuild with -DTILLSIM_MPI=ON");
}

DecomposedTraffic decomposed_traffic(const Backend&) { return {}; }
std::vector<RankFootprint> decomposed_footprint(const Backend&) { return {}; }

int serve_decomposed_backend() { return 0; }

}  // namespace tillsim
