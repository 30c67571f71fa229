// One rank's part of a decomposed run (docs/parallel.md): the grains of its slab along x, ghost
// copies of its neighbours' grains within the contact range of the slab, the Verlet list over
// both, and the step of the CPU backend (src/cpu_stages.h) over the grains it owns. Every member
// function is collective over the communicator: all ranks call it, in the same order.
#pragma once
#include <mpi.h>

#include <cstdint>
#include <vector>

#include "cpu_stages.h"
#include "grain_storage.h"
#include "mpi/slab_layout.h"
#include "tillsim/backend.h"

namespace tillsim {

class SlabEngine {
 public:
  SlabEngine(MPI_Comm comm, const BackendOptions& o);

  // The state of rank 0's `s` (read there only; the others pass nullptr) spread over the ranks:
  // parameters and clock to all, each grain to the rank of its slab.
  void upload(const State* s);
  // Rank 0's `s` gets every grain and its history in id order, the top wall and the clock
  // (the other ranks pass nullptr).
  void gather(State* s);
  void advance(int64_t steps);
  // The same on every rank (the top wall, the clock and the contact count are agreed each step).
  BackendStatus status() const;
  // Rank 0's p to every rank (the others pass anything).
  void set_params(const SimParams& p);

  // Verlet list builds since upload (all ranks build together).
  int64_t list_builds() const { return list_builds_; }
  // Grains this rank owns / holds as ghosts now.
  uint32_t owned() const { return n_own_; }
  uint32_t ghosts() const { return g_.size() - n_own_; }

 private:
  void step();
  // Migration, ghost selection, sort and bin, list build: after it each rank owns the grains in
  // its slab and holds every grain of the others within the range as a ghost.
  void redistribute();
  // The ghosts' positions and velocities from their owners (between builds).
  void refresh_ghosts();
  void compute_contacts(Real dt);
  SlotMask mask() const { return SlotMask{owned_.data()}; }

  MPI_Comm comm_;
  int rank_ = 0, ranks_ = 1;
  BackendOptions options_;
  SimParams params_{};
  SlabLayout layout_{Domain{}, 1};
  CellGrid grid_{};  // the whole domain's grid: the cell walk and minimum images of one rank
  Real half_skin_ = 0, range_ = 0;  // m
  double t_ = 0;
  int64_t step_ = 0;
  uint32_t n_total_ = 0;  // grains of the whole simulation (the wall sum's chunk shape)
  uint32_t max_seen_ = 0;

  GrainStorage g_;               // slot order of the last sort; owned and ghost grains mixed
  std::vector<uint8_t> owned_;   // per slot: 1 for a grain of this slab
  uint32_t n_own_ = 0;
  CellSort sort_;
  VerletList list_;
  bool list_valid_ = false;
  int64_t list_builds_ = 0;
  // Between builds: the slots whose x, v, w each rank q gets from this one (send_[q]), and the
  // ghost slots filled from what arrives, in arrival order (source rank, then its send order).
  std::vector<std::vector<uint32_t>> send_;
  std::vector<uint32_t> recv_;
  std::vector<int> recv_from_;  // ghosts from each rank
};

}  // namespace tillsim
