// The packing column behind the bulk porosity of `tillsim info`, the run log and the fluid's
// derived numbers: up to the active top wall, else to the highest grain top.
#include <gtest/gtest.h>

#include <cmath>

#include "test_support.h"
#include "tillsim/packing_column.h"

namespace tillsim {
namespace {

TEST(PackingColumn, PorosityUpToTheWallOrTheHighestGrain) {
  State s = test::empty_state({0, 0, -0.1}, test::v3(0.1, 0.2, 0.5), true);
  test::add_grain(s, test::v3(0.05, 0.05, -0.09), Real(0.01));
  test::add_grain(s, test::v3(0.05, 0.15, -0.08), Real(0.02));  // its top, -0.06 m, is the highest
  const double v = 4.0 / 3.0 * M_PI * (1e-6 + 8e-6);
  PackingColumn c = packing_column(s.grains, s.params.domain, s.params.top);
  ASSERT_EQ(s.params.top.mode, int32_t(TopWallMode::kNone));
  EXPECT_NEAR(c.grain_volume, v, 1e-18);
  EXPECT_NEAR(c.height, 0.04, 1e-15);
  EXPECT_NEAR(c.porosity(), 1.0 - v / (0.1 * 0.2 * 0.04), 1e-12);

  TopWall wall = s.params.top;
  wall.mode = int32_t(TopWallMode::kFixed);
  wall.z = Real(0.0);
  c = packing_column(s.grains, s.params.domain, wall);
  EXPECT_NEAR(c.height, 0.1, 1e-15);
  EXPECT_NEAR(c.porosity(), 1.0 - v / (0.1 * 0.2 * 0.1), 1e-12);

  wall.z = Real(-0.1);  // a wall on the bottom: a column of no height has no porosity
  EXPECT_TRUE(std::isnan(packing_column(s.grains, s.params.domain, wall).porosity()));
  EXPECT_TRUE(std::isnan(packing_column(GrainArrays{}, s.params.domain, s.params.top).porosity()));
}

}  // namespace
}  // namespace tillsim
