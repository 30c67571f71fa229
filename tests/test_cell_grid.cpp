// The cell list and periodic geometry: the contacts the CPU backend finds are exactly those of an
// O(N^2) minimum-image search, on random polydisperse packings with grains at the periodic faces.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <set>

#include "backend_conformance.h"
#include "tillsim/error.h"
#include "tillsim/physics/cell_grid.h"

namespace tillsim {
namespace {

using test::add_grain;
using namespace conformance;  // shared scenario builders

class CellGridContacts : public ::testing::TestWithParam<uint64_t> {};

TEST_P(CellGridContacts, MatchBruteForceAtUploadAndAfterSteps) {
  conformance::contacts_match_brute_force("cpu", GetParam());
}

INSTANTIATE_TEST_SUITE_P(Seeds, CellGridContacts, ::testing::Values(1u, 2u, 3u, 4u, 5u, 6u));

TEST(CellGrid, CellCoordClampsToEdgeCells) {
  EXPECT_EQ(cell_coord(0.25, 0.0, 10.0, 5), 2);
  EXPECT_EQ(cell_coord(0.0, 0.0, 10.0, 5), 0);
  EXPECT_EQ(cell_coord(-0.5, 0.0, 10.0, 5), 0);
  EXPECT_EQ(cell_coord(-1e-30, 0.0, 10.0, 5), 0);
  EXPECT_EQ(cell_coord(0.4999, 0.0, 10.0, 5), 4);
  EXPECT_EQ(cell_coord(0.5, 0.0, 10.0, 5), 4);
  EXPECT_EQ(cell_coord(123.0, 0.0, 10.0, 5), 4);
  EXPECT_EQ(cell_coord(1.25, 1.0, 10.0, 5), 2);  // origin offset
  // A diverged grain (far away, or NaN) must still land in a valid cell, never out of the table.
  // (volatile: evaluated at run time, as in a real run, not folded by the compiler)
  volatile Real far = 1e12, nan = std::nan(""), inf = HUGE_VAL;
  EXPECT_EQ(cell_coord(far, 0.0, 10.0, 5), 4);
  EXPECT_EQ(cell_coord(-far, 0.0, 10.0, 5), 0);
  EXPECT_EQ(cell_coord(inf, 0.0, 10.0, 5), 4);
  const int32_t c_nan = cell_coord(nan, 0.0, 10.0, 5);
  EXPECT_TRUE(c_nan >= 0 && c_nan < 5) << c_nan;
}

TEST(CellGrid, WrapCoord) {
  const Real o = -0.3, L = 0.7;
  EXPECT_NEAR(wrap_coord(0.1, o, L, 1), 0.1, test::roundoff(1e-15));
  EXPECT_NEAR(wrap_coord(o + L + 0.1, o, L, 1), o + 0.1, test::roundoff(1e-15));
  EXPECT_NEAR(wrap_coord(o - 0.1, o, L, 1), o + L - 0.1, test::roundoff(1e-15));
  EXPECT_NEAR(wrap_coord(o + 5 * L + 0.2, o, L, 1), o + 0.2, test::roundoff(1e-14));
  EXPECT_EQ(wrap_coord(o + L, o, L, 1), o);
  EXPECT_EQ(wrap_coord(o - Real(1), o, L, 0), o - Real(1));  // non-periodic: untouched
  // Rounding cases: the result is always inside [o, o + L).
  for (Real eps : {1e-18, 1e-17, 1e-16, 1e-15}) {
    for (Real p : {o - eps, o + L - eps, o + L + eps, Real(0) - eps}) {
      const Real w = wrap_coord(p, o, L, 1);
      EXPECT_GE(w, o) << p;
      EXPECT_LT(w, o + L) << p;
    }
    const Real w = wrap_coord(-eps, 0.0, 1.0, 1);
    EXPECT_GE(w, 0.0);
    EXPECT_LT(w, 1.0);
  }
}

TEST(CellGrid, MinImageIsAntisymmetricAndShortest) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int k = 0; k < 1000; ++k) {
    const Real L = 0.5, d = 0.5 * u(rng);
    const Real m = min_image(d, L, 1);
    EXPECT_EQ(min_image(-d, L, 1), -m);
    EXPECT_LE(std::abs(m), L / 2);
    EXPECT_NEAR(m, brute_image(d, L, 1), test::roundoff(1e-15));
    EXPECT_EQ(min_image(d, L, 0), d);
  }
}

TEST(CellGrid, MakeCellGridCellsAreWideEnough) {
  SimParams p;
  p.domain.origin = {0.1, -0.2, 0};
  p.domain.length = {0.1, 0.13, 0.3};
  const Real r_max = 0.0101;
  const CellGrid g = make_cell_grid(p, r_max);
  EXPECT_EQ(g.nx, 4);
  EXPECT_EQ(g.ny, 6);
  EXPECT_EQ(g.nz, 14);
  EXPECT_GE(1 / g.inv_size.x, 2 * r_max);
  EXPECT_GE(1 / g.inv_size.y, 2 * r_max);
  EXPECT_GE(1 / g.inv_size.z, 2 * r_max);
  EXPECT_EQ(g.periodic_x, 1);
}

TEST(CellGrid, PeriodicAxisShorterThanThreeCellsIsRefused) {
  SimParams p;
  p.domain.length = {0.059, 1.0, 1.0};  // 2 cells of 2 r_max = 0.02 along x
  p.domain.periodic_x = 1;
  EXPECT_THROW(make_cell_grid(p, 0.01), InputError);
  p.domain.length = {1.0, 0.05, 1.0};
  EXPECT_THROW(make_cell_grid(p, 0.01), InputError);
  p.domain.periodic_y = 0;
  EXPECT_NO_THROW(make_cell_grid(p, 0.01));  // bounded axis: any length
  p.domain.length = {0.0601, 0.05, 1.0};
  p.domain.periodic_x = 1;
  EXPECT_NO_THROW(make_cell_grid(p, 0.01));  // exactly three cells
  // The backend refuses such a state at upload.
  State s = test::empty_state({0, 0, 0}, {0.05, 0.5, 0.5}, true);
  add_grain(s, {0.02, 0.2, 0.2}, 0.01);
  s.params.dt = 1e-6;
  EXPECT_THROW(make_backend("cpu")->upload(s), InputError);
}

}  // namespace
}  // namespace tillsim
