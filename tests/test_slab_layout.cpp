// The slab bookkeeping of a decomposed run (src/mpi/slab_layout.h): who owns a position, which
// positions a neighbour needs as ghosts (periodic images included), the neighbours of a rank,
// the refusals of a decomposition that cannot run, the fluid cells a rank holds (FluidWindow), and the grain records that carry a grain
// with its contact history between ranks (GrainStorage).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>

#include "grain_storage.h"
#include "mpi/fluid_window.h"
#include "mpi/slab_layout.h"
#include "state_compare.h"
#include "test_support.h"

namespace tillsim {
namespace {

Domain domain(bool periodic) {
  Domain d;
  d.origin = {Real(-1), 0, 0};
  d.length = {Real(4), 1, 1};  // x in [-1, 3)
  d.periodic_x = periodic ? 1 : 0;
  return d;
}

TEST(SlabLayout, OwnerIsTheSlabHoldingX) {
  const SlabLayout l(domain(true), 4);  // slabs 1 m wide from x = -1
  EXPECT_EQ(l.owner(Real(-1)), 0);
  EXPECT_EQ(l.owner(Real(-0.01)), 0);
  EXPECT_EQ(l.owner(Real(0)), 1);
  EXPECT_EQ(l.owner(Real(1.5)), 2);
  EXPECT_EQ(l.owner(Real(2.999)), 3);
  // Outside a bounded axis (a grain pressed into a side wall): the end slab on its side.
  EXPECT_EQ(l.owner(Real(-1.2)), 0);
  EXPECT_EQ(l.owner(Real(3.2)), 3);
  EXPECT_EQ(l.owner(std::numeric_limits<Real>::quiet_NaN()), 0);
}

// With a fluid grid the slabs are whole cell columns: 7 columns of 4/7 m over 3 ranks are
// [0, 2), [2, 4), [4, 7), and a grain belongs to the slab of its cell.
TEST(SlabLayout, WithAFluidGridTheSlabsAreWholeCells) {
  const SlabLayout l(domain(true), 3, 7), b(domain(false), 3, 7);
  EXPECT_EQ(l.first_cell(0), 0);
  EXPECT_EQ(l.first_cell(1), 2);
  EXPECT_EQ(l.first_cell(2), 4);
  EXPECT_EQ(l.first_cell(3), 7);
  const Real h = Real(4) / Real(7);
  EXPECT_EQ(l.owner(Real(-1)), 0);
  EXPECT_EQ(l.owner(Real(-1) + Real(1.99) * h), 0);
  EXPECT_EQ(l.owner(Real(-1) + Real(2.01) * h), 1);
  EXPECT_EQ(l.owner(Real(-1) + Real(3.99) * h), 1);
  EXPECT_EQ(l.owner(Real(-1) + Real(4.01) * h), 2);
  EXPECT_EQ(l.owner(Real(2.999)), 2);
  EXPECT_EQ(b.owner(Real(-1.2)), 0);
  EXPECT_EQ(b.owner(Real(3.2)), 2);
  EXPECT_EQ(l.owner(std::numeric_limits<Real>::quiet_NaN()), 0);
  // Ghosts are measured from the cell faces: slab 1 is [-1 + 2h, -1 + 4h).
  EXPECT_TRUE(l.near(Real(-1) + Real(4.2) * h, 1, Real(0.25) * h));
  EXPECT_FALSE(l.near(Real(-1) + Real(4.3) * h, 1, Real(0.25) * h));
  EXPECT_TRUE(l.near(Real(-1) + Real(1.8) * h, 1, Real(0.25) * h));
  EXPECT_FALSE(l.near(Real(-1) + Real(1.7) * h, 1, Real(0.25) * h));
  // Every cell centre belongs to the slab of its column, on any rank count up to the columns.
  for (int p = 1; p <= 7; ++p) {
    const SlabLayout q(domain(false), p, 7);
    for (int q_ = 0; q_ < p; ++q_)
      for (int32_t i = q.first_cell(q_); i < q.first_cell(q_ + 1); ++i)
        EXPECT_EQ(q.owner(Real(-1) + (Real(i) + Real(0.5)) * h), q_) << p << " ranks, column " << i;
  }
}

TEST(SlabLayout, GhostsAreTheGrainsWithinTheRangeOfASlabByTheMinimumImage) {
  const SlabLayout p(domain(true), 4), b(domain(false), 4);
  const Real range = Real(0.25);
  // Slab 1 is [0, 1): a grain at 1.2 is near it, one at 1.3 is not.
  EXPECT_TRUE(p.near(Real(1.2), 1, range));
  EXPECT_FALSE(p.near(Real(1.3), 1, range));
  EXPECT_TRUE(p.near(Real(-0.2), 1, range));
  // Slab 0 is [-1, 0): across the periodic boundary a grain at 2.8 is 0.2 from it.
  EXPECT_TRUE(p.near(Real(2.8), 0, range));
  EXPECT_FALSE(b.near(Real(2.8), 0, range));  // no image on a bounded axis
  EXPECT_TRUE(p.near(Real(-0.9), 3, range));
  EXPECT_FALSE(p.near(Real(-0.7), 3, range));
  // The end slabs of a bounded axis reach beyond its ends.
  EXPECT_TRUE(b.near(Real(3.5), 3, range));
  EXPECT_TRUE(b.near(Real(-1.5), 0, range));
}

TEST(SlabLayout, NeighboursEachOnce) {
  const SlabLayout p4(domain(true), 4), b4(domain(false), 4), p2(domain(true), 2), one(domain(true), 1);
  EXPECT_EQ(p4.neighbours(0), (std::vector<int>{3, 1}));
  EXPECT_EQ(p4.neighbours(3), (std::vector<int>{2, 0}));
  EXPECT_EQ(b4.neighbours(0), (std::vector<int>{1}));
  EXPECT_EQ(b4.neighbours(3), (std::vector<int>{2}));
  EXPECT_EQ(p2.neighbours(0), (std::vector<int>{1}));  // left and right are the same rank
  EXPECT_TRUE(one.neighbours(0).empty());
  // Bricks: faces, edges and corners, each rank once, wrapped on a periodic axis.
  Domain d = domain(true);
  d.periodic_y = 1;
  const SlabLayout g22(d, RankGrid{2, 2}), g33(d, RankGrid{3, 3});
  EXPECT_EQ(g22.neighbours(0), (std::vector<int>{3, 2, 1}));
  EXPECT_EQ(g33.neighbours(4), (std::vector<int>{0, 1, 2, 3, 5, 6, 7, 8}));
  EXPECT_EQ(g33.neighbours(0), (std::vector<int>{8, 6, 7, 2, 1, 5, 3, 4}));
  d.periodic_x = 0, d.periodic_y = 0;
  EXPECT_EQ(SlabLayout(d, RankGrid{3, 3}).neighbours(0), (std::vector<int>{1, 3, 4}));
}

// A grain is a ghost of a brick when it is within the range of it along x and along y: beyond a
// corner too, by the minimum image on each periodic axis.
TEST(SlabLayout, BrickGhostsAreWithinTheRangeAlongBothAxes) {
  Domain d = domain(true);  // x in [-1, 3), y in [0, 1), both periodic
  d.periodic_y = 1;
  const SlabLayout l(d, RankGrid{2, 2});  // brick 0: x in [-1, 1), y in [0, 0.5)
  EXPECT_EQ(l.owner(Real(1.5), Real(0.7)), 3);
  EXPECT_TRUE(l.near(Real(1.2), Real(0.6), 0, Real(0.25), Real(0.25)));   // beyond its corner
  EXPECT_FALSE(l.near(Real(1.3), Real(0.6), 0, Real(0.25), Real(0.25)));  // too far along x
  EXPECT_FALSE(l.near(Real(1.2), Real(0.8), 0, Real(0.25), Real(0.1)));   // too far along y
  EXPECT_TRUE(l.near(Real(2.9), Real(0.95), 0, Real(0.25), Real(0.1)));   // across both periodic boundaries
  EXPECT_TRUE(l.near(Real(0.5), Real(0.95), 0, Real(0.25), Real(0.1)));
  EXPECT_FALSE(l.near(Real(0.5), Real(0.85), 0, Real(0.25), Real(0.1)));
}

// 6 x 6 grains over 0.12 m x 0.12 m (both periodic), the range 2 r_max 1.1 = 0.0224 m: slabs
// of 5 ranks fit; 6 ranks do not as slabs (0.02 m) but do as 3 x 2 bricks; 31 ranks (prime) fit
// no grid.
TEST(SlabLayout, ADecompositionThatCannotRunIsRefusedInOneLine) {
  State s = test::settling_packing(1, 6, 6, 3);  // x: 0.12 m, r about 0.01 m
  BackendOptions o;
  o.skin = 0.1;
  o.mpi_ranks = 1;
  EXPECT_EQ(decomposition_problem(s, o, "in.bin"), "");
  o.mpi_ranks = 5;  // 0.024 m slabs
  EXPECT_EQ(decomposition_problem(s, o, "in.bin"), "");
  o.mpi_ranks = 6;
  EXPECT_EQ(decomposition_problem(s, o, "in.bin"), "");
  o.ranks_xy = {6, 1};  // 0.02 m slabs, given
  const std::string thin = decomposition_problem(s, o, "in.bin");
  EXPECT_EQ(thin.rfind("in.bin: --ranks-xy 6x1 would cut domain/length x = 0.12 m into slabs 0.02 m wide, thinner "
                       "than the contact range 2 r_max (1 + skin) = 0.0224",
                       0),
            0u)
      << thin;
  EXPECT_NE(thin.find("at most 5 ranks fit along x; leave --ranks-xy out for 3x2, which fits"), std::string::npos)
      << thin;
  EXPECT_EQ(thin.find('\n'), std::string::npos);
  o.ranks_xy = {2, 6};  // 12 bricks for 6 ranks
  EXPECT_EQ(decomposition_problem(s, o, "in.bin"),
            "in.bin: --ranks-xy 2x6 makes 12 bricks, but the run has 6 MPI ranks: give px x py = 6, or launch 12 "
            "ranks (mpirun -n 12)");
  o.ranks_xy = {};
  o.mpi_ranks = 31;  // 31 x 1 and 1 x 31 are both too thin
  // The range as the messages print it (%.6g): 0.022439 m in double, 0.0224391 m in float.
  char range[32];
  std::snprintf(range, sizeof range, "%.6g", double(decomposition_range(s, o.skin)));
  const std::string none = decomposition_problem(s, o, "in.bin");
  EXPECT_EQ(none,
            "in.bin: 31 MPI ranks fit no grid of px x py bricks at least the contact range 2 r_max (1 + skin) = " +
                std::string(range) + " m wide (x takes at most 5, y at most 5): use at most 25 ranks (5x5)")
      << none;
  // A y that cannot be cut (walls 0.03 m apart): the slabs' reason.
  s.params.domain.length.y = Real(0.03);
  s.params.domain.periodic_y = 0;
  o.mpi_ranks = 6;
  const std::string slabs = decomposition_problem(s, o, "in.bin");
  EXPECT_EQ(slabs,
            "in.bin: 6 MPI ranks cut domain/length x = 0.12 m into slabs 0.02 m wide, thinner than the contact range "
            "2 r_max (1 + skin) = " +
                std::string(range) + " m: use at most 5 ranks (5x1)")
      << slabs;
}

// The grid with the least ghost surface (cut x faces times L_y plus cut y faces times L_x), a tie
// to more parts along x; a given grid is taken as it is.
TEST(SlabLayout, TheRankGridHasTheLeastGhostSurface) {
  State s = test::settling_packing(1, 6, 6, 3);  // 0.12 m x 0.12 m, periodic x and y
  BackendOptions o;
  o.skin = 0.1;
  auto grid = [&](int ranks) {
    o.mpi_ranks = ranks;
    const RankGridChoice c = choose_rank_grid(s.params, Real(0.0102), o);
    EXPECT_EQ(c.problem, "") << ranks;
    return to_string(c.grid);
  };
  EXPECT_EQ(grid(1), "1x1");
  EXPECT_EQ(grid(2), "2x1");             // a tie: slabs
  EXPECT_EQ(grid(4), "4x1");             // 4 L vs 2 L + 2 L: a tie
  EXPECT_EQ(grid(9), "3x3");             // 6 L against 9 L
  EXPECT_EQ(grid(6), "3x2");             // 6 x 1 is too thin; 3 x 2 and 2 x 3 tie
  s.params.domain.length.y = Real(0.3);  // a long y: cut it first
  EXPECT_EQ(grid(2), "1x2");
  EXPECT_EQ(grid(4), "1x4");
  // Walls along y 0.09 m apart: 2 x 2 cuts 2 faces of 0.09 m along x and 1 of 0.12 m along y
  // (0.30 m), 4 x 1 four of 0.09 m (0.36 m), 1 x 4 three of 0.12 m (0.36 m).
  s.params.domain.periodic_y = 0;
  s.params.domain.length.y = Real(0.09);
  EXPECT_EQ(grid(4), "2x2");
  o.ranks_xy = {2, 2};
  EXPECT_EQ(grid(4), "2x2");
  o.ranks_xy = {4, 1};  // not the least surface (the choice is 2 x 2), but it fits: taken as given
  EXPECT_EQ(grid(4), "4x1");
  o.ranks_xy = {2, 2};
  // The layout of a grid: rank q = qx + px qy, and each of its bricks' neighbours.
  const SlabLayout l(s.params.domain, RankGrid{2, 2});
  EXPECT_EQ(l.owner(Real(0.01), Real(0.01)), 0);
  EXPECT_EQ(l.owner(Real(0.07), Real(0.01)), 1);
  EXPECT_EQ(l.owner(Real(0.01), Real(0.08)), 2);
  EXPECT_EQ(l.owner(Real(0.07), Real(0.08)), 3);
  EXPECT_EQ(l.owner(Real(0.07), Real(0.2)), 3);  // beyond the bounded y: the end row
}

// With the fluid the bricks are whole cells: 5 x 5 cells of 0.024 m over 0.12 m x 0.12 m run as
// slabs on up to 5 ranks (one cell is wider than the range 0.0224 m); 6 ranks as slabs would leave
// one without a cell, as 3 x 2 bricks they fit.
TEST(SlabLayout, AFluidDecompositionThatCannotRunIsRefusedInOneLine) {
  State s = test::settling_packing(1, 6, 6, 3);  // x: 0.12 m, r about 0.01 m
  s.params.fluid.enabled = 1;
  s.params.fluid.nx = 5, s.params.fluid.ny = 5, s.params.fluid.nz = 3;
  BackendOptions o;
  o.skin = 0.1;
  for (int p : {1, 2, 3, 5, 6}) {
    o.mpi_ranks = p;
    EXPECT_EQ(decomposition_problem(s, o, "in.bin"), "") << p << " ranks";
  }
  o.ranks_xy = {6, 1};
  const std::string none = decomposition_problem(s, o, "in.bin");
  EXPECT_EQ(none.rfind("in.bin: --ranks-xy 6x1 would cut the 5 fluid cells along x (fluid/grid, 0.024 m each) into "
                       "slabs of whole cells, the thinnest 0 cells = 0 m wide",
                       0),
            0u)
      << none;
  EXPECT_NE(none.find("at most 5 ranks fit along x; leave --ranks-xy out for 3x2, which fits"), std::string::npos)
      << none;
  EXPECT_EQ(none.find('\n'), std::string::npos);
  o.ranks_xy = {};
  // 4 cells of 0.03 m over 3 ranks, one cell along y: slabs of 1, 1 and 2 cells, 0.03 m; a range
  // of 0.033 m (skin 0.65) needs 2 cells a slab: at most 2 ranks.
  s.params.fluid.nx = 4, s.params.fluid.ny = 1;
  o.mpi_ranks = 3;
  o.skin = 0.65;
  const std::string thin = decomposition_problem(s, o, "in.bin");
  EXPECT_NE(thin.find("in.bin: 3 MPI ranks cut the 4 fluid cells along x (fluid/grid, 0.03 m each) into slabs of "
                      "whole cells, the thinnest 1 cells = 0.03 m wide, thinner than the contact range"),
            std::string::npos)
      << thin;
  EXPECT_NE(thin.find("use at most 2 ranks (2x1)"), std::string::npos) << thin;
  // The y bricks are whole cells too: 3 cells of 0.04 m along y make 1 x 3 bricks wider than the
  // range; 4 cells along x make at most 2.
  s.params.fluid.ny = 3;
  EXPECT_EQ(decomposition_problem(s, o, "in.bin"), "");
  o.ranks_xy = {3, 1};
  const std::string given = decomposition_problem(s, o, "in.bin");
  EXPECT_NE(given.find("at most 2 ranks fit along x; leave --ranks-xy out for 1x3, which fits"), std::string::npos)
      << given;
  o.ranks_xy = {};
  // A skin of the whole diameter on cells of one diameter: a grain drifts half a cell, along x
  // and along y.
  s.params.fluid.nx = 6, s.params.fluid.ny = 6;  // 0.02 m, about 2 r_max
  for (Real& r : s.grains.radius) r = Real(0.01);
  o.skin = 1;
  o.mpi_ranks = 2;
  const std::string drift = decomposition_problem(s, o, "in.bin");
  EXPECT_EQ(drift.rfind("in.bin: --skin 1 lets a grain drift 0.01 m between list builds, half a fluid cell", 0), 0u)
      << drift;
  o.ranks_xy = {1, 2};
  EXPECT_NE(decomposition_problem(s, o, "in.bin").find("(fluid/grid: 6 cells of 0.02 m along y)"), std::string::npos);
}

// A y that the grains' drift keeps whole (cells of 0.02 m along y, a drift of 0.01045 m) and an x
// too thin to cut (2 cells of 0.025 m, the range 0.0429 m): no grid of 2 ranks runs, and the
// reason is the slabs' (y cannot be cut), not that "y takes at most 2", which 2 ranks contradict.
TEST(SlabLayout, AnAxisThatTheDriftKeepsWholeIsNotOfferedForBricks) {
  State s = test::settling_packing(1, 6, 6, 3);
  s.params.domain.length.x = Real(0.05), s.params.domain.length.y = Real(0.4);
  s.params.fluid.enabled = 1;
  s.params.fluid.nx = 2, s.params.fluid.ny = 20, s.params.fluid.nz = 3;
  for (Real& r : s.grains.radius) r = Real(0.011);
  BackendOptions o;
  o.skin = 0.95;
  o.mpi_ranks = 2;
  const std::string why = decomposition_problem(s, o, "in.bin");
  EXPECT_EQ(why,
            "in.bin: 2 MPI ranks cut the 2 fluid cells along x (fluid/grid, 0.025 m each) into slabs of whole cells, "
            "the thinnest 1 cells = 0.025 m wide, thinner than the contact range 2 r_max (1 + skin) = 0.0429 m: run "
            "it on one rank, without mpirun")
      << why;
  o.ranks_xy = {1, 2};  // given: the drift along y is the reason
  EXPECT_NE(decomposition_problem(s, o, "in.bin").find("(fluid/grid: 20 cells of 0.02 m along y)"), std::string::npos);
}

// Records of every grain, packed in reverse slot order and loaded into a new storage, give back
// the state (every field, the history rows of each grain in their order); record_x reads x; a
// storage of kept grains and records is the one of all their records.
TEST(GrainRecords, ARecordCarriesEveryFieldAndTheHistory) {
  const State s = test::run_cpu(test::settling_packing(4), 60);
  ASSERT_GT(s.history.partner.size(), s.grains.size());  // contacts with history
  GrainStorage a;
  a.load(s);
  std::vector<uint32_t> reversed(a.size());  // slots no longer ids, history columns not slots
  for (uint32_t k = 0; k < a.size(); ++k) reversed[k] = a.size() - 1 - k;
  a.reorder(reversed);
  std::vector<unsigned char> records;
  for (uint32_t k = a.size(); k-- > 0;) a.append_record(k, records);
  const size_t rb = GrainStorage::record_bytes(s.params.max_contacts);
  ASSERT_EQ(records.size(), rb * a.size());
  for (uint32_t k = 0; k < a.size(); ++k)
    EXPECT_EQ(GrainStorage::record_x(records.data() + size_t(k) * rb), s.grains.x[k]);  // (slot a.size()-1-k)
  GrainStorage b;
  b.load_records(records.data(), a.size(), s.params.max_contacts);
  State back = s;
  b.store(back);
  test::expect_states_equal(s, back, "through records");

  // The even slots kept in place, the odd ones as records: the storage of all of them as records.
  std::vector<uint32_t> keep;
  std::vector<unsigned char> odd, all;
  for (uint32_t k = 0; k < a.size(); k += 2) keep.push_back(k);
  for (uint32_t k : keep) a.append_record(k, all);
  for (uint32_t k = 1; k < a.size(); k += 2) a.append_record(k, odd);
  all.insert(all.end(), odd.begin(), odd.end());
  GrainStorage mixed, packed;
  mixed.load_kept_and_records(a, keep, odd.data(), uint32_t(odd.size() / rb));
  packed.load_records(all.data(), a.size(), s.params.max_contacts);
  State from_mixed = s, from_packed = s;
  mixed.store(from_mixed);
  packed.store(from_packed);
  test::expect_states_equal(from_packed, from_mixed, "kept and records");
  test::expect_states_equal(s, from_mixed, "kept and records against the state");
}

// A cut axis holds the brick and one ghost cell beyond each end that has a neighbour: across a
// periodic boundary too (on 3 cells the brick [1, 3) holds cell 0 at both ends), none beyond a
// wall; an uncut axis is held whole, with its wrap.
TEST(FluidWindow, AnAxisHoldsItsBrickAndOneGhostCellBeyondEachNeighbour) {
  const WindowAxis wrap = window_axis(3, true, 2, 1, 3);
  EXPECT_EQ(wrap.global, (std::vector<int32_t>{0, 1, 2, 0}));
  EXPECT_EQ(wrap.local, (std::vector<int32_t>{0, 1, 2}));
  EXPECT_EQ(wrap.first_owned, 1);
  EXPECT_EQ(wrap.owned, 2);
  EXPECT_FALSE(wrap.periodic);
  const WindowAxis wall = window_axis(7, false, 2, 0, 3);
  EXPECT_EQ(wall.global, (std::vector<int32_t>{0, 1, 2, 3}));
  EXPECT_EQ(wall.local, (std::vector<int32_t>{0, 1, 2, 3, -1, -1, -1}));
  EXPECT_EQ(wall.first_owned, 0);
  const WindowAxis first = window_axis(7, true, 3, 0, 2);
  EXPECT_EQ(first.global, (std::vector<int32_t>{6, 0, 1, 2}));
  const WindowAxis whole = window_axis(4, true, 1, 0, 4);
  EXPECT_EQ(whole.global, (std::vector<int32_t>{0, 1, 2, 3}));
  EXPECT_TRUE(whole.periodic);
}

// The window's grid indexes its cells as fluid_index does, each cell a cell of the whole grid.
TEST(FluidWindow, ItsCellsAreCellsOfTheWholeGrid) {
  FluidGrid g;
  g.nx = 7, g.ny = 3, g.nz = 5, g.periodic_x = 1, g.periodic_y = 0;
  const FluidWindow w(g, 2, 2, 3, 7, 1, 3);  // brick columns [3, 7) x rows [1, 3)
  EXPECT_EQ(w.grid().nx, 6);                 // 2, 3 .. 6, 0
  EXPECT_EQ(w.grid().ny, 3);                 // 0, 1, 2: the wall above row 2
  EXPECT_EQ(w.grid().nz, 5);
  EXPECT_EQ(w.grid().periodic_x, 0);
  EXPECT_EQ(w.n_cells(), 6u * 3u * 5u);
  EXPECT_EQ(w.column(0, 0), 5);   // the ghost beyond the periodic end, row 0
  EXPECT_EQ(w.column(1, 1), -1);  // not held
  EXPECT_EQ(w.cell(4, 2, 3), fluid_index(2, 2, 3, w.grid()));
  EXPECT_EQ(w.global_cell(w.cell(4, 2, 3), g), fluid_index(4, 2, 3, g));
  EXPECT_EQ(w.global_cell(fluid_index(5, 0, 1, w.grid()), g), fluid_index(0, 0, 1, g));
}

}  // namespace
}  // namespace tillsim
