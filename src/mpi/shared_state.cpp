#include "mpi/shared_state.h"

#include <type_traits>
#include <vector>

#include "mpi/comm.h"

namespace tillsim::mpi {

static_assert(std::is_trivially_copyable_v<SimParams> && std::is_trivially_copyable_v<TimeState> &&
                  std::is_trivially_copyable_v<StopCriterion>,
              "the shared scalars are broadcast as bytes");

State shared_part(const State& s) {
  State p;
  p.params = s.params;
  p.time = s.time;
  p.stop = s.stop;
  p.seed = s.seed;
  p.name = s.name;
  const FluidState& f = s.fluid;
  p.fluid.p = f.p, p.fluid.phi = f.phi, p.fluid.dphi_dt = f.dphi_dt, p.fluid.k = f.k;
  p.fluid.vx = f.vx, p.fluid.vy = f.vy, p.fluid.vz = f.vz;
  p.fluid.unconverged = f.unconverged;
  return p;
}

void broadcast_shared_part(MPI_Comm comm, State& s) {
  broadcast(comm, s.params);
  broadcast(comm, s.time);
  broadcast(comm, s.stop);
  broadcast(comm, s.seed);
  broadcast(comm, s.fluid.unconverged);
  broadcast_elements(comm, s.name);
  FluidState& f = s.fluid;
  for (std::vector<Real>* a : {&f.p, &f.phi, &f.dphi_dt, &f.k, &f.vx, &f.vy, &f.vz}) broadcast_elements(comm, *a);
}

}  // namespace tillsim::mpi
