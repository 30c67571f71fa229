// The packing column behind the bulk porosity of `tillsim info`, the run log and the fluid's
// derived numbers: up to the active top wall, else to the highest grain top.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "test_support.h"
#include "tillsim/packing_column.h"

namespace tillsim {
namespace {

TEST(PackingColumn, PorosityUpToTheWallOrTheHighestGrain) {
  State s = test::empty_state({0, 0, -0.1}, test::v3(0.1, 0.2, 0.5), true);
  test::add_grain(s, test::v3(0.05, 0.05, -0.09), Real(0.01));
  test::add_grain(s, test::v3(0.05, 0.15, -0.08), Real(0.02));  // its top, -0.06 m, is the highest
  const double v = 4.0 / 3.0 * M_PI * (1e-6 + 8e-6);
  // The column is summed in double from the stored Reals, each within eps/2 of its decimal value
  // (relative): r^3 within 3 eps/2, the area (two lengths) within eps, a height z + r - z0 within
  // eps/2 of each term's magnitude; double's own rounding adds a few of its epsilons.
  const double eps = std::numeric_limits<Real>::epsilon(), eps_d = std::numeric_limits<double>::epsilon();
  const double rel_v = 1.5 * eps + 8 * eps_d;
  PackingColumn c = packing_column(s.grains, s.params.domain, s.params.top);
  ASSERT_EQ(s.params.top.mode, int32_t(TopWallMode::kNone));
  EXPECT_NEAR(c.grain_volume, v, v * rel_v);
  const double h_err = (0.08 + 0.02 + 0.1) * (eps / 2 + 2 * eps_d);  // |z| + r + |z0|
  EXPECT_NEAR(c.height, 0.04, h_err);
  auto porosity_err = [&](double h, double dh) { return v / (0.1 * 0.2 * h) * (rel_v + eps + dh / h + 4 * eps_d); };
  EXPECT_NEAR(c.porosity(), 1.0 - v / (0.1 * 0.2 * 0.04), porosity_err(0.04, h_err));

  TopWall wall = s.params.top;
  wall.mode = int32_t(TopWallMode::kFixed);
  wall.z = Real(0.0);
  c = packing_column(s.grains, s.params.domain, wall);
  const double h_wall_err = 0.1 * (eps / 2 + eps_d);  // 0 - z0
  EXPECT_NEAR(c.height, 0.1, h_wall_err);
  EXPECT_NEAR(c.porosity(), 1.0 - v / (0.1 * 0.2 * 0.1), porosity_err(0.1, h_wall_err));

  wall.z = Real(-0.1);  // a wall on the bottom: a column of no height has no porosity
  EXPECT_TRUE(std::isnan(packing_column(s.grains, s.params.domain, wall).porosity()));
  EXPECT_TRUE(std::isnan(packing_column(GrainArrays{}, s.params.domain, s.params.top).porosity()));
}

}  // namespace
}  // namespace tillsim
