// for_each_neighbour: the cells next to a cell, each once, in the order of neighbour_cell (the
// order the contact gathers sum in), on bounded and periodic axes, also with fewer than 3 cells.
#include <gtest/gtest.h>

#include <set>
#include <vector>

#include "tillsim/physics/neighbour_walk.h"

namespace tillsim {
namespace {

CellGrid grid_of(int32_t nx, int32_t ny, int32_t nz, int32_t px, int32_t py) {
  CellGrid g;
  g.nx = nx, g.ny = ny, g.nz = nz;
  g.periodic_x = px, g.periodic_y = py;
  return g;
}

std::vector<uint32_t> walk(const CellGrid& g, int32_t cx, int32_t cy, int32_t cz) {
  std::vector<uint32_t> cells;
  for_each_neighbour(g, cx, cy, cz,
                     [&](int32_t ix, int32_t iy, int32_t iz) { cells.push_back(cell_index(ix, iy, iz, g)); });
  return cells;
}

TEST(NeighbourWalk, VisitsTheCellsOfNeighbourCellInItsOrder) {
  for (int32_t px = 0; px < 2; ++px)
    for (int32_t py = 0; py < 2; ++py) {
      const CellGrid g = grid_of(4, 3, 5, px, py);
      for (int32_t cz = 0; cz < g.nz; ++cz)
        for (int32_t cy = 0; cy < g.ny; ++cy)
          for (int32_t cx = 0; cx < g.nx; ++cx) {
            std::vector<uint32_t> want;
            for (int32_t c = 0; c < kNeighbourCells; ++c) {
              uint32_t cell;
              if (neighbour_cell(c, cx, cy, cz, g, &cell)) want.push_back(cell);
            }
            EXPECT_EQ(walk(g, cx, cy, cz), want) << "cell " << cx << " " << cy << " " << cz << " periodic " << px << py;
          }
    }
}

TEST(NeighbourWalk, BoundedAxesLeaveOutCellsBeyondTheEnds) {
  const CellGrid g = grid_of(5, 5, 5, 0, 0);
  EXPECT_EQ(walk(g, 0, 0, 0).size(), 8u);  // a corner
  EXPECT_EQ(walk(g, 2, 0, 0).size(), 12u);
  EXPECT_EQ(walk(g, 2, 2, 2).size(), 27u);
}

TEST(NeighbourWalk, PeriodicAxesOfFewerThanThreeCellsGiveEachCellOnce) {
  for (int32_t n = 1; n <= 3; ++n) {
    const CellGrid g = grid_of(n, n, 1, 1, 1);
    for (int32_t c = 0; c < n; ++c) {
      const std::vector<uint32_t> cells = walk(g, c, c, 0);
      EXPECT_EQ(cells.size(), size_t(n * n)) << n;
      EXPECT_EQ(std::set<uint32_t>(cells.begin(), cells.end()).size(), cells.size()) << n;
    }
  }
  int32_t out[3];
  ASSERT_EQ(neighbour_coords(0, 2, 1, out), 2);
  EXPECT_EQ(out[0], 1);  // i - 1 wrapped comes first
  EXPECT_EQ(out[1], 0);
}

}  // namespace
}  // namespace tillsim
