// The cell list and periodic geometry: the contacts the CPU backend finds are exactly those of an
// O(N^2) minimum-image search, on random polydisperse packings with grains at the periodic faces.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <set>

#include "test_support.h"
#include "tillsim/error.h"
#include "tillsim/physics/cell_grid.h"

namespace tillsim {
namespace {

using test::add_grain;

// Independent minimum image (branches, not round()).
Real brute_image(Real d, Real L, int periodic) {
  if (!periodic) return d;
  while (d > L / 2) d -= L;
  while (d < -L / 2) d += L;
  return d;
}

// All partners of every grain (grain ids and wall codes), by brute force.
std::vector<std::vector<uint32_t>> brute_contacts(const State& s) {
  const GrainArrays& g = s.grains;
  const Domain& d = s.params.domain;
  const size_t n = g.size();
  std::vector<std::vector<uint32_t>> out(n);
  for (size_t i = 0; i < n; ++i) {
    for (size_t j = 0; j < n; ++j) {
      if (i == j) continue;
      const Real dx = brute_image(g.x[i] - g.x[j], d.length.x, d.periodic_x);
      const Real dy = brute_image(g.y[i] - g.y[j], d.length.y, d.periodic_y);
      const Real dz = g.z[i] - g.z[j];
      const Real rs = g.radius[i] + g.radius[j];
      if (dx * dx + dy * dy + dz * dz < rs * rs) out[i].push_back(uint32_t(j));
    }
    const Real r = g.radius[i];
    auto wall = [&](bool touching, int w) {
      if (touching) out[i].push_back(kWallPartnerBase + uint32_t(w));
    };
    wall(s.params.bottom_wall && g.z[i] - d.origin.z < r, kWallBottom);
    wall(s.params.top.mode != int32_t(TopWallMode::kNone) && s.params.top.z - g.z[i] < r, kWallTop);
    wall(!d.periodic_x && g.x[i] - d.origin.x < r, kWallXMin);
    wall(!d.periodic_x && d.origin.x + d.length.x - g.x[i] < r, kWallXMax);
    wall(!d.periodic_y && g.y[i] - d.origin.y < r, kWallYMin);
    wall(!d.periodic_y && d.origin.y + d.length.y - g.y[i] < r, kWallYMax);
    std::sort(out[i].begin(), out[i].end());
  }
  return out;
}

// Random polydisperse grains in the box, a quarter of them straddling a periodic face or corner.
State random_packing(uint64_t seed, int n, bool px, bool py) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  const Real r0 = 0.01;
  State s = test::empty_state({-0.05, 0.02, -0.01}, {0.2, 0.16, 0.1}, true);
  s.params.domain.periodic_x = px;
  s.params.domain.periodic_y = py;
  s.params.material.E = 1e5;
  s.params.bottom_wall = 1;
  s.params.top.mode = int32_t(TopWallMode::kFixed);
  s.params.top.z = s.params.domain.origin.z + s.params.domain.length.z;
  s.params.max_contacts = 64;
  const Vec3 o = s.params.domain.origin, L = s.params.domain.length;
  for (int k = 0; k < n; ++k) {
    const Real r = r0 * Real(0.7 + 0.6 * u(rng));
    Vec3 x{o.x + L.x * u(rng), o.y + L.y * u(rng), o.z + r * Real(0.9) + (L.z - Real(1.8) * r) * u(rng)};
    const int near_face = int(u(rng) * 8);
    if (near_face == 0) x.x = o.x + r * Real(u(rng));
    if (near_face == 1) x.x = o.x + L.x - r * Real(u(rng));
    if (near_face == 2) x.y = o.y + r * Real(u(rng));
    if (near_face == 3) x.y = o.y + L.y - r * Real(u(rng)) * Real(0.999);
    add_grain(s, x, r);
  }
  // Two grains at opposite corners, touching only through both periodic faces.
  add_grain(s, {o.x + Real(0.002), o.y + Real(0.002), o.z + L.z / 2}, r0);
  add_grain(s, {o.x + L.x - Real(0.002), o.y + L.y - Real(0.002), o.z + L.z / 2}, r0);
  s.params.dt = Real(0.07) * test::time_scale(s);
  return s;
}

void expect_contacts_match(const State& s, const std::string& what) {
  const auto brute = brute_contacts(s);
  const ContactHistory& h = s.history;
  ASSERT_EQ(h.offset.size(), s.grains.size() + 1);
  size_t total = 0, periodic_pairs = 0;
  for (size_t i = 0; i < s.grains.size(); ++i) {
    std::vector<uint32_t> found(h.partner.begin() + long(h.offset[i]), h.partner.begin() + long(h.offset[i + 1]));
    std::sort(found.begin(), found.end());
    EXPECT_EQ(found, brute[i]) << what << ": grain " << i;
    EXPECT_EQ(s.grains.n_contacts[i], brute[i].size()) << what << ": grain " << i;
    total += brute[i].size();
    for (uint32_t j : brute[i])
      if (j < s.grains.size() && std::abs(s.grains.x[i] - s.grains.x[j]) + std::abs(s.grains.y[i] - s.grains.y[j]) >
                                     s.params.domain.length.y / 2)
        ++periodic_pairs;
  }
  EXPECT_GT(total, s.grains.size()) << what;  // a real test: many contacts
  if (s.params.domain.periodic_x && s.params.domain.periodic_y) {
    EXPECT_GT(periodic_pairs, 10u) << what;
  }
}

// delta_t(i, j) == -delta_t(j, i), bit for bit.
void expect_history_antisymmetric(const State& s) {
  const ContactHistory& h = s.history;
  auto find = [&](uint32_t i, uint32_t j) -> long {
    for (uint64_t k = h.offset[i]; k < h.offset[i + 1]; ++k)
      if (h.partner[k] == j) return long(k);
    return -1;
  };
  size_t nonzero = 0;
  for (uint32_t i = 0; i < s.grains.size(); ++i)
    for (uint64_t k = h.offset[i]; k < h.offset[i + 1]; ++k) {
      const uint32_t j = h.partner[k];
      if (is_wall_partner(j)) continue;
      const long kk = find(j, i);
      ASSERT_GE(kk, 0) << "contact " << i << "-" << j << " missing on " << j << "'s side";
      EXPECT_EQ(h.dx[k], -h.dx[size_t(kk)]);
      EXPECT_EQ(h.dy[k], -h.dy[size_t(kk)]);
      EXPECT_EQ(h.dz[k], -h.dz[size_t(kk)]);
      if (h.dx[k] != 0) ++nonzero;
    }
  EXPECT_GT(nonzero, 0u);
}

class CellGridContacts : public ::testing::TestWithParam<uint64_t> {};

TEST_P(CellGridContacts, MatchBruteForceAtUploadAndAfterSteps) {
  const uint64_t seed = GetParam();
  const bool px = seed % 3 != 1, py = seed % 3 != 2;  // both periodic, or one axis bounded by walls
  const State s0 = random_packing(seed, 300, px, py);
  auto b = make_backend("cpu");
  b->upload(s0);
  State s = s0;
  b->download(s);
  expect_contacts_match(s, "at upload");
  for (size_t k = 0; k < s.history.partner.size(); ++k) {
    EXPECT_EQ(s.history.dx[k], 0.0);  // new contacts start with no tangential displacement
    EXPECT_EQ(s.history.dy[k], 0.0);
    EXPECT_EQ(s.history.dz[k], 0.0);
  }
  // Grains move, some across the periodic faces; contacts are those of the downloaded positions.
  b->advance(20);
  b->download(s);
  for (size_t i = 0; i < s.grains.size(); ++i) {
    const Domain& d = s.params.domain;
    if (d.periodic_x) {
      EXPECT_TRUE(s.grains.x[i] >= d.origin.x && s.grains.x[i] < d.origin.x + d.length.x);
    }
    if (d.periodic_y) {
      EXPECT_TRUE(s.grains.y[i] >= d.origin.y && s.grains.y[i] < d.origin.y + d.length.y);
    }
  }
  expect_contacts_match(s, "after 20 steps");
  expect_history_antisymmetric(s);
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
  EXPECT_NEAR(wrap_coord(0.1, o, L, 1), 0.1, 1e-15);
  EXPECT_NEAR(wrap_coord(o + L + 0.1, o, L, 1), o + 0.1, 1e-15);
  EXPECT_NEAR(wrap_coord(o - 0.1, o, L, 1), o + L - 0.1, 1e-15);
  EXPECT_NEAR(wrap_coord(o + 5 * L + 0.2, o, L, 1), o + 0.2, 1e-14);
  EXPECT_EQ(wrap_coord(o + L, o, L, 1), o);
  EXPECT_EQ(wrap_coord(o - 1.0, o, L, 0), o - 1.0);  // non-periodic: untouched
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
    EXPECT_NEAR(m, brute_image(d, L, 1), 1e-15);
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
