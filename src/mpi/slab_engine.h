// One rank's part of a decomposed run (docs/parallel.md): the grains of its brick in x and y (a
// slab along x when the rank grid is P x 1), ghost copies of the grains of the up to 8 bricks
// around it within the contact range of the brick, the Verlet list over
// both, and the step of the CPU backend (src/cpu_stages.h) over the grains it owns. Every member
// function is collective over the communicator: all ranks call it, in the same order.
#pragma once
#include <mpi.h>

#include <cstdint>
#include <string>
#include <vector>

#include "cpu_stages.h"
#include "grain_storage.h"
#include "mpi/decomposed.h"
#include "mpi/slab_fluid.h"
#include "mpi/slab_layout.h"
#include "tillsim/backend.h"

namespace tillsim {

class SlabEngine {
 public:
  SlabEngine(MPI_Comm comm, const BackendOptions& o);

  // The state of rank 0's `s` (read there only; the others pass nullptr) spread over the ranks:
  // parameters and clock to all, each grain to the rank of its brick.
  void upload(const State* s);
  // The same for rank 0's `s` read from the file `path` (the others pass nullptr and any path): the
  // parameters and clock from `s`, the grains read by every rank, its id block of the file
  // (read_snapshot_block), and sent on to the ranks of their bricks.
  void upload_from_file(const State* s, std::string path);
  // Rank 0's `s` gets every grain and its history in id order, the top wall and the clock
  // (the other ranks pass nullptr).
  void gather(State* s);
  // Snapshot `path` of the state, written by every rank: its own grains, in one collective write
  // (write_snapshot_collective), so that no rank holds the whole state. The shared parts (params,
  // clock, stop, name) are rank 0's `s` with the top wall and clock of this engine; the others
  // pass nullptr and any path. Throws RunError on every rank when the write fails.
  void write_snapshot(const State* s, std::string path);
  void advance(int64_t steps);
  // The same on every rank (the top wall, the clock and the contact count are agreed each step).
  BackendStatus status() const;
  RankGrid rank_grid() const { return layout_.grid(); }  // px x py bricks
  // Rank 0's p to every rank (the others pass anything).
  void set_params(const SimParams& p);

  // What the run reports between snapshots, from each rank's own grains reduced over the ranks
  // (src/mpi/slab_reductions.cpp): no grain moves. The sums over the grains (Backend::grain_sums),
  // the same bits on every rank as one rank's.
  GrainSums grain_sums();
  // The watchdog scan (Backend::check) of rank 0's limits `lim`: each rank scans its own grains,
  // and the ranks' findings reduce to the problem, grain and partner one rank's scan reports.
  WatchdogReport check(const WatchdogLimits& lim);

  // Verlet list builds since upload (all ranks build together).
  int64_t list_builds() const { return list_builds_; }
  // Whole states gathered to rank 0 (gather) / spread from rank 0 (upload) since this engine was
  // made.
  int64_t gathers() const { return gathers_; }
  int64_t spreads() const { return spreads_; }
  // Grains this rank owns / holds as ghosts now.
  uint32_t owned() const { return n_own_; }
  uint32_t ghosts() const { return g_.size() - n_own_; }
  // The cells every rank holds, by rank, as of the last upload (the same on every rank).
  const std::vector<RankFootprint>& footprint() const { return footprint_; }

 private:
  // The parameters, clock and sizes of rank 0's `s` on every rank; the bricks and the grid.
  void begin_upload(const State* s);
  // Each grain of `from` as a record for the rank of its brick (out[rank]); with the fluid its
  // fluid force (rows of `fluid`, empty: 0) in the same order (forces[rank]).
  void to_owners(GrainStorage& from, const FluidState& fluid, std::vector<std::vector<unsigned char>>& out,
                 std::vector<std::vector<unsigned char>>& forces) const;
  // The records of out sent to their ranks; the received ones are this rank's grains.
  void end_upload(const std::vector<std::vector<unsigned char>>& out,
                  const std::vector<std::vector<unsigned char>>& forces);
  // The fluid stage at an upload: the grid to every rank, and at step 0 its first state.
  void begin_fluid(const State* s);
  void first_fluid_state();
  // footprint_ from every rank.
  void gather_footprint();
  // The vertical contact load (fluid/grain_load) of each owned grain, in slot order.
  std::vector<Real> owned_contact_load();
  // The fluid forces of the owned grains, as bytes in slot order (3 Reals each).
  std::vector<unsigned char> owned_fluid_forces(const std::vector<uint32_t>& slots) const;
  void step();
  // Migration, ghost selection, sort and bin, list build: after it each rank owns the grains in
  // its brick and holds every grain of the others within the range as a ghost.
  void redistribute();
  // The fluid forces of the kept grains (slots `keep` before the build) to their new slots.
  void keep_fluid_forces(const std::vector<uint32_t>& keep);
  // The ghosts' positions and velocities from their owners (between builds).
  void refresh_ghosts();
  void compute_contacts(Real dt);
  SlotMask mask() const { return SlotMask{owned_.data()}; }

  MPI_Comm comm_;
  int rank_ = 0, ranks_ = 1;
  BackendOptions options_;
  SimParams params_{};
  SlabLayout layout_{Domain{}, 1};
  CellGrid grid_{};                 // the whole domain's grid: the cell walk and minimum images of one rank
  Real r_max_ = 0;                  // m, of every grain
  Real half_skin_ = 0, range_ = 0;  // m
  // m, along x and y: range_, or half a fluid cell along the axis when wider (the porosity's reach)
  Real ghost_range_x_ = 0, ghost_range_y_ = 0;
  double t_ = 0;  // s, a double in every build (physics/clock.h)
  int64_t step_ = 0;
  uint32_t n_total_ = 0;  // grains of the whole simulation (the wall sum's chunk shape)
  uint32_t max_seen_ = 0;

  GrainStorage g_;              // slot order of the last sort; owned and ghost grains mixed
  std::vector<uint8_t> owned_;  // per slot: 1 for a grain of this brick
  uint32_t n_own_ = 0;
  CellSort sort_;
  VerletList list_;
  bool list_valid_ = false;
  int64_t list_builds_ = 0;
  int64_t gathers_ = 0, spreads_ = 0;
  std::vector<RankFootprint> footprint_;
  // Between builds: the slots whose x, v, w each rank q gets from this one (send_[q]), and the
  // ghost slots filled from what arrives, in arrival order (source rank, then its send order).
  std::vector<std::vector<uint32_t>> send_;
  std::vector<uint32_t> recv_;
  std::vector<int> recv_from_;  // ghosts from each rank

  // The pore-pressure stage (params.fluid.enabled): the cells of this brick, and each slot's
  // fluid force (owned slots; written every step).
  bool fluid_on_ = false;
  SlabFluid fluid_;
  std::vector<Real> ffx_, ffy_, ffz_;
};

}  // namespace tillsim
