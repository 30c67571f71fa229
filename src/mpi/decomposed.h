// The program's side of a run decomposed over MPI ranks (docs/parallel.md), without <mpi.h>: the
// MPI session, rank 0's backend and the loop in which the other ranks serve it. Rank 0 runs the
// whole program (the Run, every output) with a DecomposedBackend; each of its calls is sent to
// the other ranks, which run the same call on their slab of the domain.
#pragma once
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "tillsim/backend.h"

namespace tillsim {

// MPI initialised for the life of the program when an MPI launcher (mpirun, mpiexec, srun) started
// it; one rank otherwise, and in a build without MPI.
class MpiSession {
 public:
  MpiSession(int* argc, char*** argv);
  ~MpiSession();
  MpiSession(const MpiSession&) = delete;
  MpiSession& operator=(const MpiSession&) = delete;
  int rank() const { return rank_; }
  int size() const { return size_; }
  // Why this process must not run at all (one line; empty: it may): a build without MPI started
  // by an MPI launcher as several processes, or either build started by srun as several tasks
  // without PMI or PMIx. rank() is then the launcher's rank (SLURM_PROCID).
  const std::string& refusal() const { return refusal_; }
  // Rank 0, once its `tillsim run` has ended (whatever the end): the other ranks, which serve its
  // backend (serve_decomposed_backend), stop. Only then: for any other command they do nothing.
  void release_workers();

 private:
  int rank_ = 0, size_ = 1;
  bool active_ = false;  // MPI initialised
  bool released_ = false;
  std::string refusal_;
};

// Rank 0's backend of a run over o.mpi_ranks ranks (the CPU step with the Verlet list on each
// slab). Throws RunError in a build without MPI.
std::unique_ptr<Backend> make_decomposed_backend(const BackendOptions& o);

// Whole states that rank 0's decomposed backend `b` has moved through rank 0 since its last
// upload (for tests): gathered to it (its downloads), and spread from it (1 when the upload sent
// every grain from rank 0, 0 when each rank read its own from the file); -1 and -1 when `b` is not
// a decomposed backend.
struct DecomposedTraffic {
  int64_t gathers = -1, spreads = -1;
};
DecomposedTraffic decomposed_traffic(const Backend& b);

// The grid cells each rank holds arrays for, and the ranks it exchanges fluid ghost columns with, in rank order, as of the last upload (for tests and
// the memory figures of docs/parallel.md); empty when `b` is not a decomposed backend.
struct RankFootprint {
  uint64_t fluid_held = 0;        // fluid cells: its brick's and its ghost margin's (0 without the fluid)
  uint64_t fluid_owned = 0;       // fluid cells of its brick
  uint64_t contact_held = 0;      // cells of the contact grid (the cell list of the Verlet build)
  uint64_t fluid_neighbours = 0;  // ranks it exchanges fluid ghost columns with
};
std::vector<RankFootprint> decomposed_footprint(const Backend& b);

// The ranks above 0 of `tillsim run`: run rank 0's backend calls on this rank's slab until rank 0
// releases them; the exit status (0; errors are reported by rank 0, which meets the same ones).
int serve_decomposed_backend();

}  // namespace tillsim
