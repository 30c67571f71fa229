// One rank's part of a decomposed run's pore-pressure stage (docs/parallel.md): the fluid cell
// columns (i, j) of its brick (SlabLayout with the fluid grid: the brick faces are cell faces)
// and one layer of ghost columns around it, exchanged with the neighbours whenever a stage has
// written what the next one reads of them (the porosity and permeability, the rows, every
// sweep's pressures, the gradients). The 7-point stencils (the rows, the sweeps, the gradients,
// the porosity gradient of the source) read the face neighbours only, so those exchanges carry
// the face columns; a grain's fluid force interpolates the 2 x 2 x 2 cells around it, which near
// a brick corner include the diagonal column, so the gradients' exchange carries the corner
// columns too. The cells are those of CpuBackend's fluid stage, computed by the same functions of
// physics/fluid.h; each rank holds the arrays of its brick and ghost margin only (FluidWindow),
// on which the index-only functions run as on the whole grid, while the grain -> grid and grid ->
// grain steps, which place cells in space, compute on the whole grid's geometry and read and
// write the window's cells. The ghost columns travel between neighbours only. Every member
// function is collective.
#pragma once
#include <mpi.h>

#include <cstdint>
#include <utility>
#include <vector>

#include "cpu_stages.h"
#include "fluid_cells.h"
#include "host_jacobi.h"
#include "mpi/fluid_window.h"
#include "mpi/slab_layout.h"
#include "tillsim/fluid.h"
#include "tillsim/fluid_solve_log.h"
#include "tillsim/physics/fluid.h"

namespace tillsim {

class SlabFluid {
 public:
  // The grid of p over `layout` (made with the fluid grid), this rank's columns, the arrays of
  // `staged` (stage_fluid_arrays: the same on every rank), the solve count of the file and the
  // solver's round-off floor (FluidNumbers::round_off_floor of the whole state).
  // Rank 0's `staged` is sent to the others one array at a time, each cut to this rank's window
  // at once, so that a rank never holds more than one array of the whole grid.
  void begin(MPI_Comm comm, const SimParams& p, const SlabLayout& layout, FluidArrays staged, int32_t unconverged,
             Real round_off_floor);
  // The Dirichlet layers at p_top(t) (a fresh run's first fluid state, every cell of the grid).
  void set_top_layers(const TopWall& top, double t);
  // The grain -> grid step of the owned cells from the owned and ghost grains (binned), then the
  // ghost face columns' porosity and permeability.
  void grain_to_grid(const GrainView& v, const CellGrid& cg, Real dt, bool first);
  // The pressure solve of a fluid step at time t (the top wall `top`), then the gradients; the
  // stop test on the max over every rank of the residual. Throws RunError (on every rank) after
  // fluid/max_unconverged unconverged steps.
  void solve(const TopWall& top, double t, Real dt, int64_t step);  // t: s, the double clock
  // grad p of the owned cells and then of the ghost columns, corners included.
  void gradients();
  // The fluid force of each slot of the mask added to its force, and kept in fx/fy/fz (slot order,
  // resized to the view).
  void forces(const GrainView& v, const Vec3& gravity, SlotMask m, std::vector<Real>& fx, std::vector<Real>& fy,
              std::vector<Real>& fz);
  // The whole grid's p, phi, dphi_dt, k and v on every rank (each column from its owner), and the
  // count of unconverged steps, into f.
  void whole(FluidState& f) const;
  void fill(BackendStatus& st) const { log_.fill(st); }
  // Cells this rank holds arrays for (its brick and ghost margin) and owns (its brick).
  uint64_t held_cells() const { return c_.p.size(); }
  uint64_t owned_cells() const { return owned_.size(); }
  // Ranks this one sends ghost columns to or receives them from.
  uint64_t neighbours() const;

 private:
  FluidView view();
  // Which ghost columns an exchange fills: the face neighbours', or the corners' too.
  enum Ghosts { kFaces = 0, kFacesAndCorners = 1 };
  // The ghost columns of each array of `fields` from their owners (one exchange).
  void exchange(std::initializer_list<std::vector<Real>*> fields, Ghosts which = kFaces);
  HostCells owned_cells_loop() const;  // the loops over the owned cells (host_jacobi.h)

  MPI_Comm comm_ = MPI_COMM_NULL;
  int rank_ = 0, ranks_ = 1;
  FluidGrid grid_{};  // the whole grid: the geometry of the grain <-> grid steps
  FluidWindow win_;   // the held cells; win_.grid() indexes the arrays
  FluidParams fp_{};
  SlabLayout layout_{Domain{}, 1};
  // For each kind of exchange (Ghosts): the neighbours this rank sends to, and for each the local
  // columns (i' + nx' j') it sends, in the ascending order of their global index; the neighbours
  // it receives from, and for each the local columns that each received column fills (r, the
  // column's place in the message, and the local column: a column held twice, across both
  // periodic ends of a short axis, is filled twice).
  struct Peers {
    std::vector<int> to, from;
    std::vector<std::vector<uint32_t>> give;
    std::vector<std::vector<std::pair<uint32_t, uint32_t>>> take;
    std::vector<size_t> take_columns;  // columns received from each of `from`
  };
  Peers peers_[2];
  // The owned cells, in index order of the whole grid: their local and global index.
  std::vector<uint32_t> owned_, owned_global_;
  FluidCells c_;  // the window's arrays; this rank computes its brick's cells
  FluidSolveLog log_;
};

}  // namespace tillsim
