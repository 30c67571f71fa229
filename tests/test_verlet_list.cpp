// The CPU backend's Verlet list (physics/verlet_list.h): the same contacts and history as the
// cell walk with forces within the round-off of reordering their sums, a rebuild exactly when a
// grain has moved more than half the skin, and results that depend on the state alone (not on
// the skin, the rebuild times or the thread count).
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <vector>
#include <string>
#include <utility>

#include "cpu_backend.h"
#include "state_compare.h"
#include "test_support.h"
#include "tillsim/physics/verlet_list.h"

namespace tillsim {
namespace {

using NeighbourList = BackendOptions::NeighbourList;

BackendOptions verlet_options(double skin = 0.1, int threads = 0) {
  BackendOptions o;
  o.neighbour_list = NeighbourList::Verlet;
  o.skin = skin;
  o.threads = threads;
  return o;
}

CellGrid image_grid(const SimParams& p) {  // what min_image reads: the lengths and periodic axes
  CellGrid g;
  g.length = p.domain.length;
  g.periodic_x = p.domain.periodic_x;
  g.periodic_y = p.domain.periodic_y;
  return g;
}

// The history rows of grain i by partner.
std::map<uint32_t, Vec3> rows_of(const State& s, size_t i) {
  std::map<uint32_t, Vec3> m;
  const ContactHistory& h = s.history;
  for (uint64_t k = h.offset[i]; k < h.offset[i + 1]; ++k) m[h.partner[k]] = {h.dx[k], h.dy[k], h.dz[k]};
  return m;
}

// The cell walk's contact stage from `before`: the state at the contact evaluation (after the
// drift: positions, half-step velocities, the step before's history) and after the contacts.
struct CellStage {
  State mid, after;
};
CellStage cell_stage(const State& before) {
  CpuBackend b;
  b.upload(before);
  b.integrate_first_half();
  CellStage c{before, before};
  b.download(c.mid);
  b.prepare_contacts(false);
  b.compute_contacts(before.params.dt);
  b.download(c.after);
  return c;
}

// The terms of grain i's force and torque sums (its contacts in `after`, evaluated at `mid`):
// the sum of their magnitudes per component and their number.
struct Terms {
  Vec3 f_abs{0, 0, 0}, t_abs{0, 0, 0};
  int m = 0;
  double top_abs = 0;  // |z-force| of the top wall on the grain (its term of the wall force sum)
};
Vec3 abs3(Vec3 a) { return {std::fabs(a.x), std::fabs(a.y), std::fabs(a.z)}; }
Terms terms_of(const State& mid, const State& after, size_t i) {
  const GrainArrays& g = mid.grains;
  const SimParams& p = mid.params;
  const CellGrid grid = image_grid(p);
  const WallSet walls = make_walls(p);
  const std::map<uint32_t, Vec3> old = rows_of(mid, i);
  const Vec3 xi{g.x[i], g.y[i], g.z[i]}, vi{g.vx[i], g.vy[i], g.vz[i]}, wi{g.wx[i], g.wy[i], g.wz[i]};
  Terms t;
  for (const auto& [q, d_new] : rows_of(after, i)) {
    (void)d_new;
    const Vec3 d_old = old.count(q) ? old.at(q) : Vec3{0, 0, 0};
    ContactOutcome o;
    if (q < kWallPartnerBase) {
      Vec3 d{0, 0, 0};
      Real dist2 = 0;
      pair_touching(xi, g.radius[i], Vec3{g.x[q], g.y[q], g.z[q]}, g.radius[q], grid, &d, &dist2);
      o = evaluate_pair(d, dist2, g.radius[i], g.radius[q], vi, wi, Vec3{g.vx[q], g.vy[q], g.vz[q]},
                        Vec3{g.wx[q], g.wy[q], g.wz[q]}, d_old, p);
    } else {
      Real delta = 0;
      const Plane& pl = walls.plane[q - kWallPartnerBase];
      wall_touching(pl, xi, g.radius[i], &delta);
      o = evaluate_wall(pl, delta, g.radius[i], vi, wi, d_old, p);
      if (q == kWallPartnerBase + uint32_t(kWallTop)) t.top_abs = std::fabs(double(o.force.z));
    }
    t.f_abs += abs3(o.force);
    t.t_abs += abs3(o.torque);
    ++t.m;
  }
  return t;
}

// Two recursive sums of the same m terms in different orders differ by at most 2 gamma_{m-1}
// sum |term| (each is within gamma_{m-1} sum |term| of the exact sum; gamma_k = k u / (1 - k u),
// u = eps / 2: Higham, Accuracy and Stability of Numerical Algorithms, eq. 4.4). The terms
// themselves are the same bits in both (the same inputs to the same functions); the factor
// (1 + m eps) covers the rounding of the magnitude sum that gives the bound.
double reorder_bound(int m, double abs_sum) {
  if (m <= 1) return 0;  // one term (or none): no reordering, the same bits
  const double u = std::numeric_limits<Real>::epsilon() / 2;
  const double k = m - 1;
  return 2 * (k * u / (1 - k * u)) * abs_sum * (1 + m * 2 * u);
}

void expect_within_reorder(Real a, Real b, int m, double abs_sum, const std::string& what) {
  EXPECT_LE(std::fabs(double(a) - double(b)), reorder_bound(m, abs_sum))
      << what << ": " << a << " vs " << b << " (" << m << " terms, sum of magnitudes " << abs_sum << ")";
}

// The Verlet list of a shearing, settling packing (contacts form, slip and end; the top layer is
// DRIVEN and a stress-controlled wall rests on it) for 2,000 steps; before each step the cell walk
// takes the list's state and does the same step. Both must find the same contacts with the same
// history bits, and forces, torques and the wall force within the reordering bound.
TEST(VerletList, SameContactsHistoryAndForcesAsTheCellWalk) {
  State s = test::settling_packing(7);
  const int64_t steps = 2000;
  CpuBackend v(verlet_options());
  v.upload(s);
  v.advance(1);
  State before = s;
  v.download(before);
  int reordered = 0;  // steps where some force differs in its last bits (the check has teeth)
  for (int64_t k = 1; k < steps && !HasFailure(); ++k) {
    const CellStage c = cell_stage(before);
    v.advance(1);
    State vs = before;
    v.download(vs);
    const GrainArrays &a = vs.grains, &b = c.after.grains;
    bool differs = false;
    double wall_abs = 0;
    int wall_terms = 0;
    for (size_t i = 0; i < a.size(); ++i) {
      const std::string at = "grain " + std::to_string(i) + " at step " + std::to_string(vs.time.step);
      ASSERT_EQ(a.x[i], b.x[i]) << at;  // the same drift from the same state
      ASSERT_EQ(a.n_contacts[i], b.n_contacts[i]) << at;
      const auto rv = rows_of(vs, i), rc = rows_of(c.after, i);
      ASSERT_EQ(rv.size(), rc.size()) << at;
      for (const auto& [q, d] : rc) {
        ASSERT_TRUE(rv.count(q)) << at << ": partner " << q << " missing in the list's history";
        EXPECT_TRUE(rv.at(q).x == d.x && rv.at(q).y == d.y && rv.at(q).z == d.z) << at << ", partner " << q;
      }
      const Terms t = terms_of(c.mid, c.after, i);
      expect_within_reorder(a.fx[i], b.fx[i], t.m, t.f_abs.x, at + " fx");
      expect_within_reorder(a.fy[i], b.fy[i], t.m, t.f_abs.y, at + " fy");
      expect_within_reorder(a.fz[i], b.fz[i], t.m, t.f_abs.z, at + " fz");
      expect_within_reorder(a.tx[i], b.tx[i], t.m, t.t_abs.x, at + " tx");
      expect_within_reorder(a.ty[i], b.ty[i], t.m, t.t_abs.y, at + " ty");
      expect_within_reorder(a.tz[i], b.tz[i], t.m, t.t_abs.z, at + " tz");
      differs = differs || a.fx[i] != b.fx[i] || a.fy[i] != b.fy[i] || a.fz[i] != b.fz[i];
      if (t.top_abs != 0) wall_abs += t.top_abs, ++wall_terms;
    }
    expect_within_reorder(vs.params.top.force, c.after.params.top.force, wall_terms, wall_abs, "top wall force");
    reordered += differs ? 1 : 0;
    before = vs;
  }
  const int64_t builds = v.neighbour_list_builds();
  EXPECT_GT(builds, 1) << "the list was never rebuilt: the packing does not move enough to test it";
  EXPECT_LT(builds, steps / 20) << "the list is rebuilt too often to save anything";
  EXPECT_GT(reordered, 0) << "no sum came out in other bits: the orders never differed";
  std::printf("  %lld builds in %lld steps; %d steps with reordered force bits\n", (long long)builds, (long long)steps,
              reordered);
}

// After every step, the backend's build count equals that of the rule applied to the downloaded
// positions: a build when some grain has moved more than skin/2 since the last build (the skin
// small here, so that builds are frequent).
TEST(VerletList, RebuildsExactlyWhenAGrainHasMovedHalfTheSkin) {
  const State s = test::settling_packing(11);
  const double skin = 0.004;
  const Real half = Real(skin) * largest_radius(s);  // skin x 2 r_max / 2
  const CellGrid grid = image_grid(s.params);
  CpuBackend b(verlet_options(skin));
  b.upload(s);
  EXPECT_EQ(b.neighbour_list_builds(), 1);  // at upload: the forces at t = 0
  std::vector<Real> x0 = s.grains.x, y0 = s.grains.y, z0 = s.grains.z;
  int64_t expected = 1;
  State e = s;
  for (int k = 0; k < 400; ++k) {
    b.advance(1);
    b.download(e);
    bool far = false;
    for (size_t i = 0; i < e.grains.size(); ++i) {
      const Vec3 d = min_image(Vec3{e.grains.x[i] - x0[i], e.grains.y[i] - y0[i], e.grains.z[i] - z0[i]}, grid);
      far = far || dot(d, d) > half * half;
    }
    if (far) ++expected, x0 = e.grains.x, y0 = e.grains.y, z0 = e.grains.z;
    ASSERT_EQ(b.neighbour_list_builds(), expected) << "after step " << e.time.step;
  }
  EXPECT_GE(expected, 8) << "too few builds to test the rule";
}

// Two grains approach head on, 1.2 skins apart (not candidates of each other at the build), each
// moving 0.35 skin per step. After one step neither has moved half the skin: no build, no contact.
// After two steps each has moved 0.7 skin (> skin/2): the list is rebuilt and the contact, which
// the old list does not hold (a rule of "moved a whole skin" would miss it), is found.
TEST(VerletList, AGrainMovedMoreThanHalfTheSkinForcesARebuildAndItsContactIsFound) {
  State s = test::empty_state({0, 0, 0}, test::v3(0.2, 0.2, 0.2), true);
  const Real r = Real(0.01);
  const double skin_fraction = 0.1;
  const Real skin = Real(skin_fraction) * 2 * r;
  const Real gap = Real(1.2) * skin;
  test::add_grain(s, test::v3(0.1, 0.1, 0.1), r);
  test::add_grain(s, Vec3{Real(0.1) + 2 * r + gap, Real(0.1), Real(0.1)}, r);
  s.params.dt = Real(0.05) * test::time_scale(s);
  const Real v = Real(0.35) * skin / s.params.dt;
  s.grains.vx[0] = v, s.grains.vx[1] = -v;
  CpuBackend b(verlet_options(skin_fraction));
  b.upload(s);
  State e = s;
  b.advance(1);
  b.download(e);
  EXPECT_EQ(b.neighbour_list_builds(), 1);
  EXPECT_EQ(e.grains.n_contacts[0], 0u);
  b.advance(1);
  b.download(e);
  EXPECT_EQ(b.neighbour_list_builds(), 2);
  EXPECT_LT(e.grains.x[1] - e.grains.x[0], 2 * r);  // they overlap now
  EXPECT_EQ(e.grains.n_contacts[0], 1u);
  EXPECT_EQ(e.grains.n_contacts[1], 1u);
  EXPECT_LT(e.grains.fx[0], 0);  // pushed apart
  EXPECT_EQ(e.grains.fx[0], -e.grains.fx[1]);
}

// The force sums run over the candidates in ascending partner id, whatever the list holds: any
// skin, so any rebuild schedule, gives the same bits (and so does a restart: the conformance suite).
TEST(VerletList, TheSkinChangesNoBit) {
  const State s = test::settling_packing(3);
  CpuBackend thin(verlet_options(0.01)), thick(verlet_options(0.5));
  const State a = test::run(thin, s, 600);
  const State b = test::run(thick, s, 600);
  EXPECT_GT(thin.neighbour_list_builds(), thick.neighbour_list_builds());
  test::expect_states_equal(a, b, "skin 0.01 vs 0.5");
}

// One and two OpenMP threads give the same bits (the list's build, the rebuild decision and the
// gather are per grain; the offsets and the wall force sum run in a fixed order).
TEST(VerletList, OneAndTwoThreadsGiveTheSameBits) {
  const State s = test::settling_packing(5);
  CpuBackend one(verlet_options(0.001, 1)), two(verlet_options(0.001, 2));
  const State a = test::run(one, s, 30);
  const State b = test::run(two, s, 30);
  EXPECT_GT(one.neighbour_list_builds(), 2);
  EXPECT_EQ(one.neighbour_list_builds(), two.neighbour_list_builds());
  test::expect_states_equal(a, b, "1 vs 2 threads");
}

// The pair passes (verlet_pairs.h: each pair's contact law once, for both grains) give the bits of
// the per-grain gather over the same list (gather_contacts_listed, each grain evaluating its pairs
// itself), through contacts that form and end and several rebuilds, at one and two threads.
TEST(VerletList, PairPassesGiveThePerGrainGathersBits) {
  const State s = test::settling_packing(13);
  CpuBackend per_grain(verlet_options(0.01, 1)), pairs(verlet_options(0.01, 1)), pairs2(verlet_options(0.01, 2));
  per_grain.use_per_grain_gather(true);
  const State a = test::run(per_grain, s, 800);
  const State b = test::run(pairs, s, 800);
  const State c = test::run(pairs2, s, 800);
  EXPECT_GT(pairs.neighbour_list_builds(), 3);
  size_t changed = 0;  // grains whose contact count changed: contacts formed or ended
  for (size_t i = 0; i < s.grains.size(); ++i) changed += a.grains.n_contacts[i] != s.grains.n_contacts[i];
  EXPECT_GT(changed, 0u);
  test::expect_states_equal(a, b, "per-grain gather vs pair passes");
  test::expect_states_equal(a, c, "per-grain gather vs pair passes at 2 threads");
}

// With the pore-pressure grid the grain -> grid gather reads the cell bins: the list is rebuilt on
// each of its steps (every n_dem steps), so the bins are those of the current positions. The
// porosity of such a step is then the cell walk's from the same state, up to the order of its sum
// of positive grain volumes vs: |d vs| <= 2 gamma_{n-1} vs (n the grains), so |d phi| <= 2
// gamma_{n-1} (1 - phi), plus the rounding of 1 - vs / V.
TEST(VerletList, PorosityStepsRebuildTheListAndMatchTheCellWalk) {
  State s = test::settling_packing(9);
  FluidParams& f = s.params.fluid;
  f.enabled = 1;
  f.nx = f.ny = 3;
  f.nz = 4;
  f.n_dem = 10;
  f.eta = Real(2.08e-7);  // the seed's scaled fluid (the bench's)
  f.k_c = Real(3.5e-13);
  CpuBackend b(verlet_options(0.5));  // a skin thick enough to need no build of its own
  b.upload(s);
  b.advance(99);
  State before = s, a = s, c = s;
  b.download(before);
  CpuBackend cells;
  cells.upload(before);
  cells.advance(1);
  cells.download(c);
  b.advance(1);
  b.download(a);
  EXPECT_EQ(b.neighbour_list_builds(), 1 + 10);  // the upload, and the 10 grain -> grid steps
  const double u = std::numeric_limits<Real>::epsilon() / 2, n = double(s.grains.size());
  const double gamma = (n - 1) * u / (1 - (n - 1) * u);
  ASSERT_EQ(a.fluid.phi.size(), c.fluid.phi.size());
  for (size_t k = 0; k < a.fluid.phi.size(); ++k)
    EXPECT_LE(std::fabs(double(a.fluid.phi[k]) - double(c.fluid.phi[k])),
              2 * gamma * (1 - double(c.fluid.phi[k])) + 4 * u)
        << "fluid cell " << k << ": " << a.fluid.phi[k] << " vs " << c.fluid.phi[k];
}

// Candidates of a grain are the grains within r_i + r_j + skin, in ascending id, whatever their
// cells and slots.
TEST(VerletList, CandidatesAreTheGrainsWithinTheSkinInIdOrder) {
  State s = test::empty_state({0, 0, 0}, test::v3(0.12, 0.12, 0.12), true);
  const Real r = Real(0.01);
  test::add_grain(s, test::v3(0.06, 0.06, 0.06), r);           // 0: the grain
  test::add_grain(s, test::v3(0.06, 0.06, 0.06 + 0.0215), r);  // 1: gap 0.0015 < skin 0.002
  test::add_grain(s, test::v3(0.06 - 0.0219, 0.06, 0.06), r);  // 2: gap 0.0019 < skin
  test::add_grain(s, test::v3(0.06, 0.06 + 0.0221, 0.06), r);  // 3: gap 0.0021 > skin
  test::add_grain(s, test::v3(0.06 + 0.0205, 0.06, 0.06), r);  // 4: gap 0.0005
  const CellGrid grid = make_cell_grid(s.params, Real(1.1) * r);
  // Slots in the opposite order of ids, one cell per grain where they differ.
  GrainStorage st;
  State rev = s;
  for (size_t i = 0; i < 5; ++i) {
    const size_t j = 4 - i;
    rev.grains.x[i] = s.grains.x[j], rev.grains.y[i] = s.grains.y[j], rev.grains.z[i] = s.grains.z[j];
  }
  st.load(rev);
  GrainView g = st.view();
  for (uint32_t k = 0; k < 5; ++k) g.id[k] = 4 - k;
  st.cell_start.assign(grid.n_cells(), 0);
  st.cell_end.assign(grid.n_cells(), 0);
  for (uint32_t k = 0; k < 5; ++k) {  // one grain per cell here: cell c holds slot k
    const uint32_t c = cell_of(Vec3{g.x[k], g.y[k], g.z[k]}, grid);
    ASSERT_EQ(st.cell_end[c], 0u) << "two grains in one cell";
    st.cell_start[c] = k, st.cell_end[c] = k + 1;
  }
  g = st.view();
  const uint32_t slot0 = 4;  // id 0
  const Real half_skin = Real(0.1) * r;
  ASSERT_EQ(verlet_count_candidates(slot0, g, grid, half_skin), 3u);
  uint32_t out[3];
  verlet_fill_candidates(slot0, g, grid, half_skin, out);
  EXPECT_EQ(g.id[out[0]], 1u);
  EXPECT_EQ(g.id[out[1]], 2u);
  EXPECT_EQ(g.id[out[2]], 4u);
}

}  // namespace
}  // namespace tillsim

namespace tillsim {
namespace {

// The wall force's fixed shape (verlet_chunk_sum): power-of-two chunks near sqrt(n), each summed
// in id order, then the chunk sums in order; the CPU backend's top-wall force is that sum of the
// grains' terms by id (the CUDA backend runs the same two passes).
TEST(VerletList, WallForceSumHasTheChunkedShape) {
  EXPECT_EQ(verlet_sum_chunk(10), 64u);
  EXPECT_EQ(verlet_sum_chunks(10), 1u);
  EXPECT_EQ(verlet_sum_chunk(10000), 128u);
  EXPECT_EQ(verlet_sum_chunks(10000), 79u);
  EXPECT_EQ(verlet_sum_chunk(1000000), 1024u);
  EXPECT_EQ(verlet_sum_chunks(1000000), 977u);
  EXPECT_EQ(verlet_sum_chunks(0), 0u);
  // Terms whose serial sum and chunked sum differ: 1 after 1e16 is lost serially, kept in its chunk.
  const uint32_t n = 200;  // chunks of 64: [0, 64), [64, 128), [128, 192), [192, 200)
  std::vector<Real> t(n, Real(0));
  t[0] = Real(1e16);
  t[64] = Real(1);
  t[65] = Real(1);
  t[128] = Real(-1e16);
  Real serial = 0;
  for (Real x : t) serial += x;
  std::vector<Real> partial(verlet_sum_chunks(n));
  for (uint32_t b = 0; b < partial.size(); ++b) partial[b] = verlet_chunk_sum(t.data(), n, b);
  EXPECT_EQ(partial[1], Real(2));
  const Real chunked = verlet_sum_of_chunks(partial.data(), uint32_t(partial.size()));
  if (sizeof(Real) == 8) {
    EXPECT_EQ(serial, Real(0));  // (1e16 + 1 + 1 rounds back to 1e16)
    EXPECT_EQ(chunked, Real(2));
  }
  // The nonzero terms alone, by id (a decomposed run's gathered parts), give the same bits.
  std::vector<std::pair<uint32_t, Real>> parts;
  for (uint32_t i = 0; i < n; ++i)
    if (t[i] != Real(0)) parts.emplace_back(i, t[i]);
  const Real sparse = verlet_sum_of_nonzero_terms(parts.data(), parts.size(), n);
  EXPECT_EQ(std::memcmp(&sparse, &chunked, sizeof(Real)), 0) << sparse << " against " << chunked;
}

}  // namespace
}  // namespace tillsim
