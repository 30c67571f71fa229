// CPU-GPU parity of the CUDA backend, run on a real GPU (every case skips without one):
// one step agrees to round-off, 1000 steps agree in bulk statistics, GPU runs are bitwise
// reproducible, download/upload round trips are exact, and contact overflow is an error.
// Every case runs with each contact gather of the CUDA backend (kCudaGathers: one thread per
// grain, 8 lanes, a warp per grain), and the gathers agree with each other bit for bit.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <iostream>
#include <memory>
#include <random>
#include <string>
#include <tuple>
#include <vector>

#include "backend_spec.h"
#include "gpu_test_support.h"
#include "state_compare.h"
#include "test_support.h"
#include "cpu_backend.h"
#include "tillsim/error.h"
#if defined(TILLSIM_HAVE_CUDA)
#include "cuda_backend.h"
#endif

namespace tillsim::test {
namespace {

// A random polydisperse packing (radii r0 * [0.8, 1.0]) on a jittered lattice: a FIXED bottom
// layer on the bottom plane, a DRIVEN top layer under a stress-controlled top wall, random
// velocities; x periodic, y periodic or bounded by side walls.
State parity_packing(uint64_t seed, bool periodic_y, int nx = 10, int ny = 10, int nz = 8) {
  LatticePacking o;
  o.nx = nx, o.ny = ny, o.nz = nz;
  o.spacing = 1.99;
  o.radius0 = 0.9, o.radius_span = 0.1;
  o.jitter = 0.05;
  o.layer_step = 1;
  o.fixed_bottom = true;
  o.periodic_y = periodic_y;
  return lattice_packing(seed, o);
}

// The CUDA backend on device 0 with the contact gather `gather` ("" = the auto choice).
std::unique_ptr<Backend> gpu(const std::string& gather = "") { return make_backend("cuda", gather_options(gather)); }

double max_abs(const std::vector<Real>& a) {
  double m = 0;
  for (Real v : a) m = std::max(m, std::fabs(double(v)));
  return m;
}

// Largest |a_i - b_i| over a group of fields (e.g. the three force components), relative to the
// largest |a_i| of the group: round-off shows as ~1e-16, a physics difference as >> 1e-12.
double group_error(const std::vector<const std::vector<Real>*>& a, const std::vector<const std::vector<Real>*>& b) {
  double scale = 0, err = 0;
  for (size_t f = 0; f < a.size(); ++f) {
    scale = std::max(scale, max_abs(*a[f]));
    for (size_t i = 0; i < a[f]->size(); ++i) err = std::max(err, std::fabs(double((*a[f])[i] - (*b[f])[i])));
  }
  return scale > 0 ? err / scale : err;
}

void expect_round_off_equal(const State& c, const State& g, const char* when) {
  const GrainArrays &a = c.grains, &b = g.grains;
  ASSERT_EQ(a.size(), b.size());
  const double e_f = group_error({&a.fx, &a.fy, &a.fz}, {&b.fx, &b.fy, &b.fz});
  const double e_t = group_error({&a.tx, &a.ty, &a.tz}, {&b.tx, &b.ty, &b.tz});
  const double e_x = group_error({&a.x, &a.y, &a.z}, {&b.x, &b.y, &b.z});
  const double e_v = group_error({&a.vx, &a.vy, &a.vz}, {&b.vx, &b.vy, &b.vz});
  const double e_w = group_error({&a.wx, &a.wy, &a.wz}, {&b.wx, &b.wy, &b.wz});
  std::cout << "[parity " << when << "] relative max error: force " << e_f << ", torque " << e_t << ", position " << e_x
            << ", velocity " << e_v << ", angular velocity " << e_w << "\n";
  EXPECT_LE(e_f, kRoundOff) << when;
  EXPECT_LE(e_t, kRoundOff) << when;
  EXPECT_LE(e_x, kRoundOff) << when;
  EXPECT_LE(e_v, kRoundOff) << when;
  EXPECT_LE(e_w, kRoundOff) << when;
  EXPECT_EQ(a.n_contacts, b.n_contacts) << when;
  EXPECT_EQ(c.history.offset, g.history.offset) << when;
  EXPECT_EQ(c.history.partner, g.history.partner) << when;
  const double scale_wall = std::max(std::fabs(double(c.params.top.force)), 1e-300);
  EXPECT_LE(std::fabs(double(c.params.top.force - g.params.top.force)) / scale_wall, kRoundOff) << when;
  EXPECT_LE(std::fabs(double(c.params.top.z - g.params.top.z)), kRoundOff * double(c.params.top.z)) << when;
  EXPECT_EQ(c.time.step, g.time.step);
}

// Parameter: (periodic y, gather).
class OneStepParity : public ::testing::TestWithParam<std::tuple<bool, std::string>> {
 protected:
  std::unique_ptr<Backend> gpu() const { return test::gpu(std::get<1>(GetParam())); }
};

TEST_P(OneStepParity, ForcesTorquesPositionsAgreeToRoundOff) {
  TILLSIM_REQUIRE_GPU();
  const bool periodic_y = std::get<0>(GetParam());
  const State s = parity_packing(periodic_y ? 7 : 8, periodic_y);
  // Step 0 (the priming force evaluation at upload), then one step.
  expect_round_off_equal(run_cpu(s, 0), run(*gpu(), s, 0), "after upload");
  expect_round_off_equal(run_cpu(s, 1), run(*gpu(), s, 1), "after one step");
  expect_round_off_equal(run_cpu(s, 10), run(*gpu(), s, 10), "after ten steps");
}

INSTANTIATE_TEST_SUITE_P(BoundariesAndGathers, OneStepParity,
                         ::testing::Combine(::testing::Values(true, false), ::testing::ValuesIn(kCudaGathers)),
                         [](const ::testing::TestParamInfo<std::tuple<bool, std::string>>& i) {
                           return (std::get<0>(i.param) ? std::string("PeriodicXY_") : std::string("SideWallsY_")) +
                                  std::get<1>(i.param);
                         });

// The suites below run once per gather (parameter: the --gather name); gpu() makes backends with it.
class ByGather : public ::testing::TestWithParam<std::string> {
 protected:
  std::unique_ptr<Backend> gpu() const { return test::gpu(GetParam()); }
};

// The top wall with its own Coulomb coefficient (walls/top/mu): frictionless and low-friction
// walls on the DRIVEN top layer (the shear setup) give the CPU's forces, torques and motion.
TEST_P(ByGather, OwnTopWallFrictionAgreesToRoundOff) {
  TILLSIM_REQUIRE_GPU();
  for (Real mu_w : {Real(0), Real(0.1)}) {
    State s = parity_packing(9, true);
    s.params.top.own_mu = 1;
    s.params.top.mu = mu_w;
    const std::string when = "top wall mu " + std::to_string(double(mu_w));
    expect_round_off_equal(run_cpu(s, 0), run(*gpu(), s, 0), (when + ", after upload").c_str());
    expect_round_off_equal(run_cpu(s, 10), run(*gpu(), s, 10), (when + ", after ten steps").c_str());
    EXPECT_EQ(run(*gpu(), s, 10).params.top.mu, mu_w) << "the download keeps the wall's friction";
  }
}

struct BulkStats {
  std::vector<double> vx;  // mean v_x of grains in each z bin, m/s
  double porosity = 0;     // of the bulk slab (between 1/4 and 3/4 of the wall height)
  double wall_z = 0;       // m
};

BulkStats bulk_stats(const State& s, int bins) {
  BulkStats b;
  const GrainArrays& g = s.grains;
  const double h = double(s.params.top.z - s.params.domain.origin.z);
  std::vector<double> sum(bins, 0.0);
  std::vector<int> count(bins, 0);
  const double z0 = 0.25 * h, z1 = 0.75 * h;
  double solid = 0;
  for (size_t i = 0; i < g.size(); ++i) {
    const double z = double(g.z[i] - s.params.domain.origin.z);
    const int k = std::min(bins - 1, std::max(0, int(z / h * bins)));
    sum[k] += double(g.vx[i]);
    ++count[k];
    if (z >= z0 && z < z1) solid += 4.0 / 3.0 * M_PI * std::pow(double(g.radius[i]), 3);
  }
  for (int k = 0; k < bins; ++k) b.vx.push_back(count[k] ? sum[k] / count[k] : 0.0);
  const double slab = double(s.params.domain.length.x * s.params.domain.length.y) * (z1 - z0);
  b.porosity = 1.0 - solid / slab;
  b.wall_z = double(s.params.top.z);
  return b;
}

TEST_P(ByGather, BulkStatisticsAgreeAfter1000Steps) {
  TILLSIM_REQUIRE_GPU();
  const State s = parity_packing(11, true, 12, 12, 10);
  const State c = run_cpu(s, 1000);
  const State g = run(*gpu(), s, 1000);
  const int bins = 8;
  const BulkStats a = bulk_stats(c, bins), b = bulk_stats(g, bins);
  // Tolerances: the drive speed is 0.05 m/s; chaos amplifies round-off, so the two runs differ
  // grain by grain, but their statistics must agree.
  const double tol_vx = 0.05 * 0.05;  // 5 % of the drive speed in every bin
  const double tol_phi = 5e-3;        // porosity of the bulk slab
  const double tol_wall = 1e-4;       // m: 1 % of a grain radius
  double e_vx = 0;
  for (int k = 0; k < bins; ++k) e_vx = std::max(e_vx, std::fabs(a.vx[k] - b.vx[k]));
  std::cout << "[parity 1000 steps] max |d mean v_x| over " << bins << " z bins " << e_vx << " m/s (tol " << tol_vx
            << "), |d porosity| " << std::fabs(a.porosity - b.porosity) << " (tol " << tol_phi << ", cpu " << a.porosity
            << "), |d wall z| " << std::fabs(a.wall_z - b.wall_z) << " m (tol " << tol_wall << ", cpu " << a.wall_z
            << ")\n";
  const double e_pos = group_error({&c.grains.x, &c.grains.y, &c.grains.z}, {&g.grains.x, &g.grains.y, &g.grains.z});
  std::cout << "[parity 1000 steps] grain-by-grain relative position difference " << e_pos << "\n";
  EXPECT_LE(e_vx, tol_vx);
  EXPECT_LE(std::fabs(a.porosity - b.porosity), tol_phi);
  EXPECT_LE(std::fabs(a.wall_z - b.wall_z), tol_wall);
  EXPECT_EQ(c.time.step, g.time.step);
}

// Two GPU states, bit for bit (state_compare.h).
void expect_identical(const State& a, const State& b, const char* what) { expect_states_equal(a, b, what); }

TEST_P(ByGather, TwoGpuRunsGiveIdenticalBits) {
  TILLSIM_REQUIRE_GPU();
  const State s = parity_packing(21, true);
  const State a = run(*gpu(), s, 300);
  const State b = run(*gpu(), s, 300);
  expect_identical(a, b, "two backends");
  auto one = gpu();  // the same backend object, uploaded twice
  const State c = run(*one, s, 300);
  const State d = run(*one, s, 300);
  expect_identical(a, c, "first and reused backend");
  expect_identical(c, d, "reused backend");
}

TEST_P(ByGather, DownloadUploadRoundTripPreservesTheState) {
  TILLSIM_REQUIRE_GPU();
  const State s = parity_packing(31, false);
  auto first = gpu();
  const State mid = run(*first, s, 100);
  auto second = gpu();
  second->upload(mid);
  State back = mid;
  second->download(back);
  expect_identical(mid, back, "upload then download");
  // A run continued from the downloaded state equals the uninterrupted run, bit for bit.
  first->advance(100);
  State uninterrupted = mid;
  first->download(uninterrupted);
  second->advance(100);
  State restarted = mid;
  second->download(restarted);
  expect_identical(uninterrupted, restarted, "restart from a download");
  const BackendStatus st = second->status();
  EXPECT_EQ(st.step, 200);
  EXPECT_GT(st.max_contacts_seen, 0u);
}

// Three grains in a column closing in on each other: the middle one gets two contacts.
State colliding_column(int32_t max_contacts) {
  const Real r = Real(0.01);
  State s = empty_state({0, 0, 0}, {6 * r, 6 * r, 20 * r}, false);
  s.params.max_contacts = max_contacts;
  add_grain(s, {3 * r, 3 * r, 5 * r}, r, {0, 0, Real(1)});
  add_grain(s, {3 * r, 3 * r, Real(7.01) * r}, r);
  add_grain(s, {3 * r, 3 * r, Real(9.02) * r}, r, {0, 0, Real(-1)});
  s.params.dt = Real(0.07) * time_scale(s);
  return s;
}

std::string overflow_message(Backend& b, const State& s, int64_t steps) {
  try {
    b.upload(s);
    b.advance(steps);
  } catch (const RunError& e) {
    return e.what();
  }
  return "";
}

TEST_P(ByGather, MaxContactsOverflowRaisesRunError) {
  TILLSIM_REQUIRE_GPU();
  const State s = colliding_column(1);
  const std::string on_gpu = overflow_message(*gpu(), s, 2000);
  EXPECT_NE(on_gpu.find("max_contacts"), std::string::npos) << on_gpu;
  EXPECT_NE(on_gpu.find("grain 1 "), std::string::npos) << on_gpu;
  auto cpu = make_backend("cpu");
  EXPECT_EQ(on_gpu, overflow_message(*cpu, s, 2000)) << "the CPU backend reports the same grain and step";
  // With room for both contacts the same run goes through.
  auto b = gpu();
  b->upload(colliding_column(2));
  EXPECT_NO_THROW(b->advance(2000));
  EXPECT_EQ(b->status().step, 2000);
}

TEST_P(ByGather, OverflowAtUploadOfADensePacking) {
  TILLSIM_REQUIRE_GPU();
  State s = parity_packing(41, true, 6, 6, 5);
  for (Real& r : s.grains.radius) r = Real(0.0115);  // every lattice neighbour overlaps: ~6 contacts
  s.params.max_contacts = 2;
  const std::string m = overflow_message(*gpu(), s, 1);
  EXPECT_NE(m.find("max_contacts = 2"), std::string::npos) << m;
}

INSTANTIATE_TEST_SUITE_P(Gathers, ByGather, ::testing::ValuesIn(kCudaGathers),
                         [](const ::testing::TestParamInfo<std::string>& i) { return i.param; });

#if defined(TILLSIM_HAVE_CUDA)
// The gather a backend runs for an uploaded state, forced through BackendOptions::gather.
std::string gather_run(const State& s, const std::string& gather, int64_t steps, State* out) {
  auto b = gpu(gather);
  *out = run(*b, s, steps);
  return cuda_gather_name(*b);
}
#endif

TEST(CudaParity, AllGathersGiveIdenticalBits) {
  TILLSIM_REQUIRE_GPU();
#if defined(TILLSIM_HAVE_CUDA)
  for (bool periodic_y : {true, false}) {
    const State s = parity_packing(periodic_y ? 51 : 52, periodic_y);
    State ref, other;
    EXPECT_EQ(gather_run(s, "thread", 300, &ref).rfind("thread", 0), 0u);
    for (const std::string g : {"lanes8", "lanes16", "warp"}) {
      const std::string ran = gather_run(s, g, 300, &other);
      EXPECT_EQ(ran.rfind(g, 0), 0u) << "asked for " << g << ", ran " << ran;
      expect_identical(ref, other, ("thread vs " + g).c_str());
    }
    // The automatic choice for this small packing is a lane gather; it must agree too.
    const std::string ran = gather_run(s, "", 300, &other);
    std::cout << "[cuda] auto gather for " << s.grains.size() << " grains: " << ran << "\n";
    expect_identical(ref, other, "thread vs auto");
  }
#endif
}

// Steps replayed from CUDA graphs and steps launched one kernel at a time (--no-graphs) give the
// same bits: 300 steps cover both graph sizes (64 and 8) and the single steps after them.
TEST(CudaParity, GraphsOnAndOffGiveIdenticalBits) {
  TILLSIM_REQUIRE_GPU();
  const State s = parity_packing(53, true);
  BackendOptions direct;
  direct.graphs = false;
  const State with_graphs = run(*gpu(), s, 300);
  const State without = run(*make_backend("cuda", direct), s, 300);
  expect_identical(with_graphs, without, "graphs vs --no-graphs");
}

// --- The Verlet list (--neighbour-list verlet) on both backends: the same bits ---

BackendOptions verlet_options(double skin, bool graphs = true) {
  BackendOptions o;
  o.neighbour_list = BackendOptions::NeighbourList::Verlet;
  o.skin = skin;
  o.graphs = graphs;
  return o;
}

// The parity packing with a constant wall stress: the sinusoidal one calls sin(), whose last bit
// may differ between host and device, and the Verlet cases ask for every bit.
State verlet_packing(uint64_t seed, bool periodic_y) {
  State s = parity_packing(seed, periodic_y);
  s.params.top.sigma_amp = 0;
  return s;
}

// Parameter: (periodic y, skin). The small skin rebuilds every few steps, the usual one seldom.
class VerletParity : public ::testing::TestWithParam<std::tuple<bool, double>> {};

// After upload, 1, 10 and 300 steps the CUDA Verlet list gives the CPU Verlet list's state bit for
// bit (forces, torques, history, the wall), and rebuilds on the same steps (the same build count).
TEST_P(VerletParity, SameBitsAndBuildsAsTheCpuVerletList) {
  TILLSIM_REQUIRE_GPU();
#if defined(TILLSIM_HAVE_CUDA)
  const auto [periodic_y, skin] = GetParam();
  const State s = verlet_packing(periodic_y ? 61 : 62, periodic_y);
  for (int64_t steps : {0, 1, 10, 300}) {
    CpuBackend cpu(verlet_options(skin));
    const State c = run(cpu, s, steps);
    auto g = make_backend("cuda", verlet_options(skin));
    const State d = run(*g, s, steps);
    const std::string when = std::to_string(steps) + " steps, skin " + std::to_string(skin);
    expect_identical(c, d, when.c_str());
    EXPECT_EQ(cuda_neighbour_list_builds(*g), uint64_t(cpu.neighbour_list_builds())) << when;
    std::cout << "[verlet parity] " << when << ": " << cpu.neighbour_list_builds() << " builds\n";
  }
  // The small skin must have rebuilt within the 300 steps (the test exercises the rebuild).
  if (skin < 0.05) {
    CpuBackend cpu(verlet_options(skin));
    run(cpu, s, 300);
    EXPECT_GT(cpu.neighbour_list_builds(), 2) << "no rebuild in 300 steps: the case tests nothing";
  }
#endif
}

INSTANTIATE_TEST_SUITE_P(BoundariesAndSkins, VerletParity,
                         ::testing::Combine(::testing::Values(true, false), ::testing::Values(0.1, 0.005)),
                         [](const ::testing::TestParamInfo<std::tuple<bool, double>>& i) {
                           return (std::get<0>(i.param) ? std::string("PeriodicXY_") : std::string("SideWallsY_")) +
                                  (std::get<1>(i.param) > 0.05 ? "Skin10" : "Skin05");
                         });

// Graphs on and off, and a restart from a download, give the same bits with the list.
TEST(CudaVerletParity, GraphsOffAndRestartGiveTheSameBits) {
  TILLSIM_REQUIRE_GPU();
  const State s = verlet_packing(63, true);
  const State with_graphs = run(*make_backend("cuda", verlet_options(0.01)), s, 300);
  const State without = run(*make_backend("cuda", verlet_options(0.01, false)), s, 300);
  expect_identical(with_graphs, without, "graphs vs --no-graphs (Verlet list)");
  const State mid = run(*make_backend("cuda", verlet_options(0.01)), s, 150);
  const State restarted = run(*make_backend("cuda", verlet_options(0.01)), mid, 150);
  expect_identical(with_graphs, restarted, "restart at step 150 (Verlet list)");
}

#if defined(TILLSIM_HAVE_CUDA)
// The device memory the estimate promises covers what an upload holds (the ensemble's check
// relies on it), with and without the list.
TEST(CudaParity, MemoryEstimateCoversTheUploadedBuffers) {
  TILLSIM_REQUIRE_GPU();
  const State s = verlet_packing(65, true);
  for (const BackendOptions& o : {BackendOptions{}, verlet_options(0.1)}) {
    auto b = make_backend("cuda", o);
    b->upload(s);
    const uint64_t held = cuda_device_bytes(*b), estimate = cuda_state_bytes(s, o);
    std::cout << "[cuda memory] " << to_string(o.neighbour_list) << ": estimate " << estimate << " B, held " << held
              << " B\n";
    EXPECT_GE(estimate, held) << to_string(o.neighbour_list);
    EXPECT_LE(estimate, held + held / 4) << to_string(o.neighbour_list) << ": the estimate is far above the need";
  }
  EXPECT_GT(cuda_free_bytes(0), 0u);
}
#endif

TEST(CudaParity, DescriptionNamesTheCard) {
  TILLSIM_REQUIRE_GPU();
  auto b = gpu();
  EXPECT_EQ(b->name(), "cuda");
  EXPECT_NE(b->description().find("compute capability"), std::string::npos) << b->description();
  std::cout << "[cuda] " << b->description() << "\n";
}

TEST(CudaParity, MissingDeviceIsAClearError) {
#if defined(TILLSIM_HAVE_CUDA)
  std::string why;
  EXPECT_FALSE(cuda_backend_usable(1000, &why));
  EXPECT_FALSE(why.empty());
  BackendOptions missing;
  missing.device = 1000;
  EXPECT_THROW(make_backend("cuda", missing), RunError);
#else
  GTEST_SKIP() << "this build has no CUDA backend";
#endif
}

}  // namespace
}  // namespace tillsim::test
