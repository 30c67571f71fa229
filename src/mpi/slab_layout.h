// The bricks of a decomposed run (docs/parallel.md): a grid of px x py ranks over x and y, rank
// q = qx + px qy owning the grains whose x lies in brick column qx and whose y lies in brick row
// qy. Along each axis cut into P parts, part a owns [o + a L / P, o + (a + 1) L / P); a grain
// outside the domain along a bounded axis (a grain pressed into a side wall) belongs to the end
// part on its side. With a fluid grid of n cells along the axis the parts are whole cells
// instead: part a owns the cell columns [floor(a n / P), floor((a + 1) n / P)) and the grains
// whose cell (floor((x - o) n / L), clamped) is one of them, so that the brick faces are cell
// faces. py = 1 is the slabs along x. Plain geometry, no MPI.
#pragma once
#include <string>
#include <vector>

#include "tillsim/backend_options.h"
#include "tillsim/params.h"
#include "tillsim/state.h"

namespace tillsim {

// One axis of the layout, cut into `parts` parts (1: not cut).
class LayoutAxis {
 public:
  LayoutAxis() = default;
  // cells: the fluid grid's cells along the axis (0: no fluid grid, parts of equal width).
  LayoutAxis(Real origin, Real length, bool periodic, int parts, int32_t cells = 0);
  int parts() const { return parts_; }
  // The first cell of part a (a = parts: the cell count); only with cells > 0.
  int32_t first_cell(int a) const { return int32_t(int64_t(a) * cells_ / parts_); }
  // The part that holds u (NaN: part 0).
  int owner(Real u) const;
  // The part that holds cell i (0 <= i < cells; only with cells > 0).
  int part_of_cell(int32_t i) const { return int(((int64_t(i) + 1) * parts_ - 1) / cells_); }
  // Whether u lies within `range` (m) of part a: on a periodic axis by the minimum image; every u
  // when the axis is not cut. Generous by a few ulp of the domain, so that no grain that is
  // needed is left out.
  bool near(Real u, int a, Real range) const;
  // The part next to a on side d (-1, +1), wrapped on a periodic axis; -1 beyond a bounded end
  // or when the axis is not cut.
  int step(int a, int d) const;

 private:
  Real lo(int a) const;
  Real origin_ = 0, length_ = 1;
  bool periodic_ = false;
  int parts_ = 1;
  int32_t cells_ = 0;
};

class SlabLayout {
 public:
  // Slabs along x: `ranks` x 1.
  SlabLayout(const Domain& d, int ranks, int32_t cells_x = 0);
  // Bricks of grid.x x grid.y (cells_x, cells_y: the fluid grid's, 0: none).
  SlabLayout(const Domain& d, RankGrid grid, int32_t cells_x = 0, int32_t cells_y = 0);
  int ranks() const { return ax_.parts() * ay_.parts(); }
  RankGrid grid() const { return {ax_.parts(), ay_.parts()}; }
  const LayoutAxis& x() const { return ax_; }
  const LayoutAxis& y() const { return ay_; }
  int rank(int a, int b) const { return a + ax_.parts() * b; }  // of brick column a, row b
  int part_x(int q) const { return q % ax_.parts(); }
  int part_y(int q) const { return q / ax_.parts(); }
  // The first cell column of slab q along x (only with cells_x > 0 and py = 1).
  int32_t first_cell(int q) const { return ax_.first_cell(q); }
  // The rank whose brick holds (x, y) (NaN: part 0 along that axis).
  int owner(Real x, Real y = 0) const { return rank(ax_.owner(x), ay_.owner(y)); }
  // Whether (x, y) lies within range_x of brick q along x and within range_y along y (a NaN
  // grain is everyone's: the watchdog names it).
  bool near(Real x, Real y, int q, Real range_x, Real range_y) const;
  bool near(Real x, int q, Real range) const { return near(x, 0, q, range, range); }  // (slabs)
  // The ranks of the up to 8 bricks around q (faces, edges, corners; wrapped on a periodic axis),
  // each once, q itself left out.
  std::vector<int> neighbours(int q) const;

 private:
  LayoutAxis ax_, ay_;
};

// 2 r_max (1 + skin), m: a grain farther than this from a brick along x or y is no candidate of
// any grain of the brick.
Real decomposition_range(Real r_max, double skin);
Real decomposition_range(const State& s, double skin);

// The rank grid of a run over o.mpi_ranks ranks: o.ranks_xy when given, else the grid of
// px x py = o.mpi_ranks that every brick fits (decomposition_problem) with the least ghost surface
// (cut x faces times L_y plus cut y faces times L_x; a tie goes to more parts along x, so that
// the slabs along x stay where they fit as well). Empty problem: `grid` runs.
struct RankGridChoice {
  RankGrid grid;
  std::string problem;  // one line, without the file name: why no grid runs, and the fix
};
RankGridChoice choose_rank_grid(const SimParams& p, Real r_max, const BackendOptions& o);

// The bricks of a run of p over o.mpi_ranks ranks (choose_rank_grid; of whole fluid cells when
// the fluid is on). Throws std::logic_error when no grid runs (decomposition_problem first).
SlabLayout slab_layout_of(const SimParams& p, Real r_max, const BackendOptions& o);

// Empty when state s (read from `file`) can run over o.mpi_ranks ranks, else the one-line reason
// and the fix: bricks thinner than the range (with the fluid: the thinnest brick of whole cells),
// or, with the fluid, more parts than cells along an axis or a skin that lets a grain drift half
// a cell.
std::string decomposition_problem(const State& s, const BackendOptions& o, const std::string& file);

}  // namespace tillsim
