// The slabs along x of a decomposed run (docs/parallel.md): rank q of P owns the grains whose x
// lies in [x0 + q L / P, x0 + (q + 1) L / P); a grain outside the domain along a bounded x (a
// grain pressed into a side wall) belongs to the end slab on its side. Plain geometry, no MPI.
#pragma once
#include <string>
#include <vector>

#include "tillsim/backend_options.h"
#include "tillsim/params.h"
#include "tillsim/state.h"

namespace tillsim {

class SlabLayout {
 public:
  SlabLayout(const Domain& d, int ranks);
  int ranks() const { return ranks_; }
  Real width() const { return length_ / Real(ranks_); }  // m
  // The rank whose slab holds x (NaN: rank 0).
  int owner(Real x) const;
  // Whether x lies within `range` (m) of slab q along x: on a periodic axis by the minimum image.
  // Generous by a few ulp of the domain, so that no grain that is needed is left out.
  bool near(Real x, int q, Real range) const;
  // The ranks next to q along x, each once (none when P = 1; the other rank when P = 2, periodic
  // or not; the two neighbours, wrapped on a periodic axis, otherwise).
  std::vector<int> neighbours(int q) const;

 private:
  Real lo(int q) const { return origin_ + length_ * Real(q) / Real(ranks_); }
  Real origin_, length_;
  int periodic_;
  int ranks_;
};

// The contact range of the decomposed Verlet list, m: a grain farther than this from a slab along
// x is no candidate of any grain of the slab (2 r_max + skin, the skin a fraction of 2 r_max).
Real decomposition_range(const State& s, double skin);

// Empty when state s (read from `file`) can run over o.mpi_ranks ranks, else the one-line reason
// and the fix: the pore-pressure stage (not decomposed yet), or slabs thinner than the range.
std::string decomposition_problem(const State& s, const BackendOptions& o, const std::string& file);

}  // namespace tillsim
