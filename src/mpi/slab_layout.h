// The slabs along x of a decomposed run (docs/parallel.md): rank q of P owns the grains whose x
// lies in [x0 + q L / P, x0 + (q + 1) L / P); a grain outside the domain along a bounded x (a
// grain pressed into a side wall) belongs to the end slab on its side. With a fluid grid of n
// cells along x the slabs are whole cells instead: rank q owns the cell columns
// [floor(q n / P), floor((q + 1) n / P)) and the grains whose cell (floor((x - x0) n / L),
// clamped) is one of them, so that the slab faces are cell faces. Plain geometry, no MPI.
#pragma once
#include <string>
#include <vector>

#include "tillsim/backend_options.h"
#include "tillsim/params.h"
#include "tillsim/state.h"

namespace tillsim {

class SlabLayout {
 public:
  // cells_x: the fluid grid's cells along x (0: no fluid grid, slabs of equal width).
  SlabLayout(const Domain& d, int ranks, int32_t cells_x = 0);
  int ranks() const { return ranks_; }
  Real width() const { return length_ / Real(ranks_); }  // m, the mean width
  // The first cell column of slab q (q = P: the column count); only with cells_x > 0.
  int32_t first_cell(int q) const { return int32_t(int64_t(q) * cells_x_ / ranks_); }
  // The rank whose slab holds x (NaN: rank 0).
  int owner(Real x) const;
  // Whether x lies within `range` (m) of slab q along x: on a periodic axis by the minimum image.
  // Generous by a few ulp of the domain, so that no grain that is needed is left out.
  bool near(Real x, int q, Real range) const;
  // The ranks next to q along x, each once (none when P = 1; the other rank when P = 2, periodic
  // or not; the two neighbours, wrapped on a periodic axis, otherwise).
  std::vector<int> neighbours(int q) const;

 private:
  Real lo(int q) const;
  Real origin_, length_;
  int periodic_;
  int ranks_;
  int32_t cells_x_;
};

// The contact range of the decomposed Verlet list, m: a grain farther than this from a slab along
// x is no candidate of any grain of the slab (2 r_max + skin, the skin a fraction of 2 r_max).
Real decomposition_range(const State& s, double skin);

// The slabs of state s over `ranks` ranks: of whole fluid cells when the fluid is on.
SlabLayout slab_layout_of(const SimParams& p, int ranks);

// Empty when state s (read from `file`) can run over o.mpi_ranks ranks, else the one-line reason
// and the fix: slabs thinner than the range (with the fluid: the thinnest slab of whole cells),
// or, with the fluid, more ranks than cell columns or a skin that lets a grain drift half a cell.
std::string decomposition_problem(const State& s, const BackendOptions& o, const std::string& file);

}  // namespace tillsim
