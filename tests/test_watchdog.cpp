// The run watchdog (NaN, grains too fast, overlaps, the top wall leaving the domain) and the
// memory limits.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <limits>
#include <memory>
#include <utility>

#include "run_support.h"
#include "test_support.h"
#include "tillsim/driver.h"
#include "tillsim/error.h"
#include "tillsim/format.h"
#include "tillsim/limits.h"
#include "tillsim/physics/verlet_list.h"
#include "tillsim/timestep.h"
#include "tillsim/validate.h"
#include "tillsim/watchdog.h"

namespace tillsim {
namespace {

bool has(const std::string& m, const std::string& s) { return m.find(s) != std::string::npos; }

TEST(Watchdog, HealthyRunIsNotFlagged) {
  const State s = test::settling_packing(4);
  auto b = make_backend("cpu");
  b->upload(s);
  for (int k = 0; k < 10; ++k) {
    b->advance(100);
    const WatchdogReport r = b->check(s.params, {});
    ASSERT_TRUE(r.ok()) << watchdog_message(r, s.params);
  }
  State end = s;
  b->download(end);
  EXPECT_TRUE(watchdog_scan(end).ok());
}

TEST(Watchdog, InjectedNaNVelocityIsNamed) {
  State s = test::settling_packing(4);
  s.time.step = 1;  // a restart state: upload() evaluates no forces, so only grain 17 is bad
  s.grains.vy[17] = std::numeric_limits<Real>::quiet_NaN();  // bypasses validation: straight to the backend
  auto b = make_backend("cpu");
  b->upload(s);
  WatchdogReport r = b->check(s.params, {});
  ASSERT_EQ(r.code, kWatchNonFinite);
  EXPECT_EQ(r.grain, 17u);
  EXPECT_EQ(r.step, 1);
  EXPECT_EQ(watchdog_scan(s).grain, 17u);  // the host reference agrees
  // A NaN position touches everything (pair_touching), so the step itself may stop on the
  // contact count; the driver then asks the watchdog, which still names the cause.
  try {
    b->advance(7);
  } catch (const RunError&) {}
  r = b->check(s.params, {});
  ASSERT_EQ(r.code, kWatchNonFinite);
  EXPECT_GE(r.step, 1);
  const std::string m = watchdog_message(r, s.params);
  EXPECT_TRUE(has(m, "at step " + std::to_string(r.step))) << m;
  EXPECT_TRUE(has(m, "grain " + std::to_string(r.grain))) << m;
  EXPECT_TRUE(has(m, "time step too large")) << m;
  EXPECT_EQ(m.find('\n'), std::string::npos);
}

TEST(Watchdog, GrainMovingTooFarPerStep) {
  State s = test::settling_packing(4);
  s.grains.vz[9] = Real(0.3) * s.grains.radius[9] / s.params.dt;  // 0.3 r per step
  auto b = make_backend("cpu");
  b->upload(s);
  const WatchdogReport r = b->check(s.params, {});
  ASSERT_EQ(r.code, kWatchTooFast) << watchdog_message(r, s.params);
  EXPECT_EQ(r.grain, 9u);
  EXPECT_NEAR(double(r.value), 0.3, 1e-6);
  EXPECT_TRUE(has(watchdog_message(r, s.params), "time step is likely too large"));
}

TEST(Watchdog, GrainSpinningTooFast) {
  State s = test::settling_packing(4);
  s.grains.wz[7] = Real(1e9);  // rad/s: finite, and far beyond any rotation a step can resolve
  auto b = make_backend("cpu");
  b->upload(s);
  const WatchdogReport r = b->check(s.params, {});
  ASSERT_EQ(r.code, kWatchSpin) << watchdog_message(r, s.params);
  EXPECT_EQ(r.grain, 7u);
  // |w| dt in Real: the squared norm, its root and the product with dt round once each (< 2
  // epsilons of Real in all); 4 of them, or the double tolerance where that is larger.
  const double spin = 1e9 * double(s.params.dt), eps = double(std::numeric_limits<Real>::epsilon());
  EXPECT_NEAR(double(r.value), spin, std::max(1e-9, 4 * eps) * spin);
  const std::string m = watchdog_message(r, s.params);
  EXPECT_TRUE(has(m, "rad per step") && has(m, "grains/angular_velocity")) << m;
  EXPECT_EQ(m.find('\n'), std::string::npos);
}

TEST(Watchdog, LargeOverlapNamesBothGrains) {
  State s = test::empty_state({0, 0, 0}, test::v3(0.2, 0.2, 0.2), true);
  const Real r = Real(0.01);
  test::add_grain(s, test::v3(0.1, 0.1, 0.1), r);
  test::add_grain(s, test::v3(0.1 + 1.4 * 0.01, 0.1, 0.1), r);  // 60% of r
  test::add_grain(s, test::v3(0.05, 0.05, 0.05), r);
  s.params.dt = Real(1e-9);
  auto b = make_backend("cpu");
  b->upload(s);
  b->advance(1);
  const WatchdogReport w = b->check(s.params, {});
  ASSERT_EQ(w.code, kWatchOverlap) << watchdog_message(w, s.params);
  EXPECT_TRUE((w.grain == 0 && w.partner == 1) || (w.grain == 1 && w.partner == 0));
  EXPECT_NEAR(double(w.value), 0.6, 1e-3);
  EXPECT_TRUE(has(watchdog_message(w, s.params), "stiffness"));
}

TEST(Watchdog, TopWallLeavingTheDomain) {
  State s = test::settling_packing(4);
  s.params.top.z = s.params.domain.origin.z + s.params.domain.length.z * Real(1.5);
  auto b = make_backend("cpu");
  b->upload(s);
  const WatchdogReport r = b->check(s.params, {});
  ASSERT_EQ(r.code, kWatchWall);
  EXPECT_TRUE(has(watchdog_message(r, s.params), "top wall"));
}

// Every backend compiled in (CUDA when a device is usable, with its device scan and with the host
// scan) finds the same problems as the CPU.
TEST(Watchdog, EveryBackendFindsTheSameProblems) {
  BackendOptions host_scan;
  host_scan.watchdog_scan = BackendOptions::WatchdogScan::Host;
  const std::pair<const char*, BackendOptions> kinds[] = {{"cpu", {}}, {"cuda", {}}, {"cuda", host_scan}};
  for (const auto& [kind, options] : kinds) {
    std::unique_ptr<Backend> b;
    try {
      b = make_backend(kind, options);
    } catch (const RunError&) {
      continue;  // not compiled in, or no device
    }
    SCOPED_TRACE(std::string(kind) + ", watchdog scan " + to_string(options.watchdog_scan));
    State s = test::settling_packing(4);
    b->upload(s);
    b->advance(300);
    EXPECT_TRUE(b->check(s.params, {}).ok());
    State bad = s;
    bad.time.step = 1;
    bad.grains.vx[11] = std::numeric_limits<Real>::infinity();
    b->upload(bad);
    WatchdogReport r = b->check(bad.params, {});
    EXPECT_EQ(r.code, kWatchNonFinite);
    EXPECT_EQ(r.grain, 11u);
    State fast = s;
    fast.grains.vz[5] = Real(0.5) * s.grains.radius[5] / s.params.dt;
    b->upload(fast);
    r = b->check(fast.params, {});
    EXPECT_EQ(r.code, kWatchTooFast);
    EXPECT_EQ(r.grain, 5u);
    State spin = s;
    spin.grains.wy[3] = Real(1e9);
    b->upload(spin);
    r = b->check(spin.params, {});
    EXPECT_EQ(r.code, kWatchSpin);
    EXPECT_EQ(r.grain, 3u);
    State ov = test::empty_state({0, 0, 0}, test::v3(0.2, 0.2, 0.2), true);
    test::add_grain(ov, test::v3(0.1, 0.1, 0.1), Real(0.01));
    test::add_grain(ov, test::v3(0.1 + 1.3 * 0.01, 0.1, 0.1), Real(0.01));
    ov.params.dt = Real(1e-9);
    b->upload(ov);
    b->advance(2);
    r = b->check(ov.params, {});
    EXPECT_EQ(r.code, kWatchOverlap);
    EXPECT_NEAR(double(r.value), 0.7, 1e-3);
  }
}

// A run with a time step 10x the stability bound (--force) stops with the watchdog's message; the
// last good snapshot is intact and not overwritten, the diverged state is in NAME.crash.bin.
TEST(Watchdog, TimeStepTenTimesTooLargeStopsTheRun) {
  const auto dir = test::fresh_dir("wd_dt");
  State s = test::settling_packing(6);
  for (Real& r : s.grains.radius) r *= Real(0.9);  // no initial overlaps (a valid fresh input)
  s.name = "wd";
  s.params.dt = 10 * max_stable_time_step(s);
  s.time.t_end = 4000 * s.params.dt;
  s.time.file_dt = 200 * s.params.dt;
  RunOptions opt = test::cpu_run_options(s, dir);
  opt.force = true;
  std::string msg;
  try {
    run_simulation(opt);
    FAIL() << "the run did not stop";
  } catch (const RunError& e) {
    msg = e.what();
  }
  EXPECT_TRUE(has(msg, "watchdog")) << msg;
  EXPECT_TRUE(has(msg, "at step")) << msg;
  EXPECT_TRUE(has(msg, "grain ")) << msg;
  EXPECT_TRUE(has(msg, "time step")) << msg;
  EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
  const std::string crash = (dir / "out" / "wd.crash.bin").string();
  ASSERT_TRUE(std::filesystem::exists(crash)) << msg;
  EXPECT_TRUE(has(msg, crash)) << msg;
  // Every snapshot on disk reads back and validates (none holds the diverged state).
  int snapshots = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir / "out")) {
    const std::string p = e.path().string();
    if (p.find(".output") == std::string::npos || p.substr(p.size() - 4) != ".bin") continue;
    ++snapshots;
    EXPECT_NO_THROW(read_state(p)) << p;
    EXPECT_TRUE(watchdog_scan(read_state_unvalidated(p)).ok()) << p;
  }
  EXPECT_GE(snapshots, 1);
  EXPECT_TRUE(has(msg, "last good snapshot is")) << msg;
  // The crash file holds the bad state for inspection (it reads structurally).
  EXPECT_NO_THROW(read_state_unvalidated(crash));
}

TEST(Limits, MemoryNeededIsCheckedBeforeAllocating) {
  State s = test::settling_packing(4);
  const uint64_t n = s.grains.size();
  EXPECT_NO_THROW(check_cpu_memory(s, 0));  // unknown: no check
  EXPECT_NO_THROW(check_cpu_memory(s, uint64_t(1) << 40));
  const uint64_t avail = cpu_backend_bytes(n / 2, s.params.max_contacts, 1, 0) + 1000;
  try {
    check_cpu_memory(s, avail);
    FAIL() << "accepted";
  } catch (const RunError& e) {
    const std::string m = e.what();
    EXPECT_TRUE(has(m, "not enough memory")) << m;
    EXPECT_TRUE(has(m, std::to_string(n) + " grains")) << m;
    EXPECT_TRUE(has(m, "at most ")) << m;
    const uint64_t fit = std::stoull(m.substr(m.find("at most ") + 8));
    const uint64_t cells = std::stoull(m.substr(m.find("max_contacts 24, ") + 17));
    EXPECT_GT(fit, 0u);
    EXPECT_LT(fit, n);
    // The largest count that fits: fit grains do, one more does not.
    EXPECT_LE(cpu_backend_bytes(fit, s.params.max_contacts, cells, 0), avail);
    EXPECT_GT(cpu_backend_bytes(fit + 1, s.params.max_contacts, cells, 0), avail);
  }
  // Through the backend, before anything is allocated: BackendOptions::memory_limit_bytes.
  BackendOptions tight;
  tight.memory_limit_bytes = 4096;
  EXPECT_THROW(make_backend("cpu", tight)->upload(s), RunError);
  EXPECT_NO_THROW(make_backend("cpu")->upload(s));
}

// The Verlet list's memory counts in the CPU backend's estimate and check: a limit between the cell
// walk's need and the list's refuses the list, naming it, and lets the cell walk run.
TEST(Limits, TheVerletListCountsInTheCpuEstimate) {
  const State s = test::settling_packing(4);
  const uint64_t n = s.grains.size();
  BackendOptions verlet;
  verlet.neighbour_list = BackendOptions::NeighbourList::Verlet;
  const uint64_t cells = cpu_state_bytes(s), listed = cpu_state_bytes(s, verlet);
  EXPECT_GE(listed, cells + n * (kVerletRoomPerGrain * 4 + 4 * sizeof(Real))) << cells << " vs " << listed;
  EXPECT_EQ(verlet_list_bytes(n) % 4, 0u);
  const uint64_t limit = (cells + listed) / 2;
  EXPECT_NO_THROW(check_cpu_memory(s, limit));
  try {
    check_cpu_memory(s, limit, verlet);
    FAIL() << "the list's memory was not counted";
  } catch (const RunError& e) {
    EXPECT_TRUE(has(e.what(), "the Verlet list")) << e.what();
    const std::string m = e.what();
    const uint64_t fit = std::stoull(m.substr(m.find("at most ") + 8));
    EXPECT_LT(fit, n);
  }
  verlet.memory_limit_bytes = limit;
  EXPECT_THROW(make_backend("cpu", verlet)->upload(s), RunError);
  BackendOptions walk;
  walk.memory_limit_bytes = limit;
  EXPECT_NO_THROW(make_backend("cpu", walk)->upload(s));
}

// The pair passes' arrays count in the CPU estimate of the list: per candidate its partner and
// mirror, its touching bits and its history row, force and torque; per grain its owned suffix and
// its walls' touching bits and rows.
TEST(Limits, TheVerletPairEntriesCountInTheCpuEstimate) {
  const uint64_t n = 1000;
  const uint64_t per_candidate = 2 * sizeof(uint32_t) + sizeof(uint8_t) + 3 * sizeof(Vec3);
  const uint64_t per_grain = sizeof(uint32_t) + uint64_t(kMaxWalls) * (sizeof(uint8_t) + sizeof(Vec3));
  EXPECT_GE(verlet_list_bytes(n), n * (uint64_t(kVerletRoomPerGrain) * per_candidate + per_grain));
}

// The CUDA members of an ensemble together against the device's free memory: one line with the
// total, the free figure and the fix.
TEST(Limits, CudaMembersTogetherAreCheckedAgainstTheFreeDeviceMemory) {
  const std::vector<MemoryNeed> members = {{"a.bin", 3000}, {"b.bin", 5000}, {"c.bin", 2000}};
  EXPECT_NO_THROW(check_cuda_memory_total(members, 10000, 0));
  EXPECT_NO_THROW(check_cuda_memory_total(members, 0, 0));  // unknown: no check
  EXPECT_NO_THROW(check_cuda_memory_total({{"a.bin", 9000}}, 1000, 0));  // one member: checked at its upload
  try {
    check_cuda_memory_total(members, 9999, 1);
    FAIL() << "accepted";
  } catch (const RunError& e) {
    const std::string m = e.what();
    EXPECT_TRUE(has(m, "10000 bytes") && has(m, "9999 bytes") && has(m, "CUDA device 1")) << m;
    EXPECT_TRUE(has(m, "fewer members per process") && has(m, "at most 1 ") && has(m, "b.bin")) << m;
    EXPECT_FALSE(has(m, "\n")) << m;
  }
}

// `tillsim run --memory-limit` (RunOptions::backend_options) reaches the CPU backend's check.
TEST(Limits, RunMemoryLimitReachesTheCheck) {
  const auto dir = test::fresh_dir("wd_mem");
  State s = test::settling_packing(4);
  for (Real& r : s.grains.radius) r *= Real(0.9);  // a valid fresh input, as above
  s.name = "mem";
  s.time.t_end = 400 * s.params.dt;
  s.time.file_dt = 200 * s.params.dt;
  RunOptions opt = test::cpu_run_options(s, dir);
  opt.backend_options.memory_limit_bytes = 4096;
  try {
    run_simulation(opt);
    FAIL() << "a run in 4096 bytes was accepted";
  } catch (const RunError& e) {
    EXPECT_TRUE(has(e.what(), "not enough memory")) << e.what();
    EXPECT_TRUE(has(e.what(), "only 3.81e-06 GiB")) << e.what();  // 4096 bytes
  }
}

}  // namespace
}  // namespace tillsim
