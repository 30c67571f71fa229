// The parts of a run on their own: the output schedule, the stop rules (a stop request from the
// program), the status file and the duration format; and a stop request through run_simulation.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <csignal>
#include <fstream>
#include <random>
#include <sstream>

#include "run_support.h"
#include "test_support.h"
#include "tillsim/run.h"

namespace tillsim {
namespace {

TEST(OutputSchedule, OutputsFallOnTheMultiplesOfFileDt) {
  const double dt = 0.1, fdt = 1.0;
  OutputSchedule s(0.0, dt, fdt);
  EXPECT_EQ(s.next_k(), 1);
  EXPECT_DOUBLE_EQ(s.next_stop(10.0), 1.0);
  EXPECT_DOUBLE_EQ(s.next_stop(0.5), 0.5);  // t_end first
  s.advance(0.5);                           // an off-grid stop does not move the schedule
  EXPECT_EQ(s.next_k(), 1);
  s.advance(0.96);  // within half a step of the output time
  EXPECT_EQ(s.next_k(), 2);
  EXPECT_TRUE(s.reached(0.96, 1.0));
  EXPECT_FALSE(s.reached(0.94, 1.0));
}

TEST(OutputSchedule, AContinuedRunNumbersOnFromTheFirstOutputAfterItsTime) {
  EXPECT_EQ(OutputSchedule::first_file_index(0, 2.5, 0.1, 1.0), 3);
  EXPECT_EQ(OutputSchedule::first_file_index(7, 2.5, 0.1, 1.0), 7);  // the snapshot's own index
  EXPECT_EQ(OutputSchedule(2.5, 0.1, 1.0).next_k(), 3);
  EXPECT_EQ(OutputSchedule(2.96, 0.1, 1.0).next_k(), 4);  // 3 s is reached already
}

// The index is computed, not counted up to: a snapshot at t = 1e12 s with file_dt = 1 ms is
// 1e15 outputs from 0 (a loop from 0 never finished); and it is the loop's answer everywhere.
TEST(OutputSchedule, TheFirstIndexIsComputedAtAnyTime) {
  EXPECT_EQ(OutputSchedule::first_file_index(0, 1e12, 1e-6, 1e-3), int64_t(1000000000000000));
  EXPECT_EQ(OutputSchedule(1e12, 1e-6, 1e-3).next_k(), int64_t(1000000000000000));
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(0, 1);
  for (int i = 0; i < 2000; ++i) {
    const double file_dt = std::pow(10.0, -4 + 4 * u(rng)), dt = file_dt * u(rng);
    const double t = i % 2 ? std::floor(200 * u(rng)) * file_dt : 200 * file_dt * u(rng);  // on and off the grid
    int64_t k = 0;
    while (double(k) * file_dt < t + 0.5 * dt) ++k;
    EXPECT_EQ(OutputSchedule::first_file_index(0, t, dt, file_dt), k) << t << " " << dt << " " << file_dt;
  }
}

TEST(StopRules, AStopRequestEndsTheRunWithItsSignal) {
  State s = test::empty_state({0, 0, 0}, test::v3(1, 1, 1), true);
  s.params.dt = Real(0.1);
  s.time.t_end = Real(10);
  std::atomic<int> sig{0};
  RunOptions opt;
  opt.stop_signal = &sig;
  const auto t0 = std::chrono::steady_clock::now();
  StopRules rules(s, opt, t0);
  BackendStatus st;
  st.t = Real(1);
  EXPECT_FALSE(rules.after_chunk(s, st, t0));
  sig.store(SIGTERM);
  const std::optional<StopRequest> stop = rules.after_chunk(s, st, t0);
  ASSERT_TRUE(stop);
  EXPECT_STREQ(stop->reason, "signal");
  EXPECT_EQ(stop->signal, SIGTERM);
  EXPECT_TRUE(rules.at_end(9.96, 10.0));
  EXPECT_FALSE(rules.at_end(9.9, 10.0));
}

TEST(StopRules, TheWallLimitStopsOnlyBeforeTheEndTime) {
  State s = test::empty_state({0, 0, 0}, test::v3(1, 1, 1), true);
  s.params.dt = Real(0.1);
  s.time.t_end = Real(10);
  RunOptions opt;
  opt.max_wall_s = 1;
  const auto t0 = std::chrono::steady_clock::now();
  StopRules rules(s, opt, t0);
  BackendStatus st;
  st.t = Real(5);
  EXPECT_FALSE(rules.after_chunk(s, st, t0));
  const auto later = t0 + std::chrono::seconds(2);
  ASSERT_TRUE(rules.after_chunk(s, st, later));
  EXPECT_STREQ(rules.after_chunk(s, st, later)->reason, "wall limit");
  st.t = Real(10);
  EXPECT_FALSE(rules.after_chunk(s, st, later));
}

TEST(StatusFile, WritesOneKeyValuePerLine) {
  const auto dir = test::fresh_dir("run_parts_status");
  State s = test::empty_state({0, 0, 0}, test::v3(1, 1, 1), true);
  s.time.t = Real(0.5);
  s.time.t_end = Real(2);
  s.time.step = 7;
  const StatusFile f(dir.string(), "x", "cpu");
  f.write(s, "out/x.output00001.bin", "running");
  std::ifstream in(f.path());
  std::stringstream text;
  text << in.rdbuf();
  EXPECT_EQ(text.str(),
            "time 0.5\nt_end 2\npercent 25\nstep 7\nlast_file out/x.output00001.bin\nstate running\nbackend cpu\n");
}

TEST(Progress, FormatDuration) {
  EXPECT_EQ(format_duration(0), "0:00:00");
  EXPECT_EQ(format_duration(3725.4), "1:02:05");
  EXPECT_EQ(format_duration(-1), "?");
}

TEST(Run, AStopRequestBeforeTheFirstChunkEndsTheRunWithAFinalSnapshot) {
  const double r = 0.01;
  State s = test::empty_state({0, 0, 0}, test::v3(8 * r, 8 * r, 12 * r), true);
  s.params.material.E = Real(1e6);
  s.params.gravity = test::v3(0, 0, -9.81);
  s.params.bottom_wall = 1;
  test::add_grain(s, test::v3(4 * r, 4 * r, 2 * r), Real(r));
  s.params.dt = Real(0.07) * test::time_scale(s);
  s.time.file_dt = Real(1000 * double(s.params.dt));
  s.time.t_end = Real(5000 * double(s.params.dt));
  s.name = "stopreq";
  RunOptions opt = test::cpu_run_options(s, test::fresh_dir("run_parts_stop"));
  std::atomic<int> sig{SIGINT};
  opt.stop_signal = &sig;
  const RunSummary sum = run_simulation(opt);
  EXPECT_EQ(sum.stop_reason, "signal");
  EXPECT_EQ(sum.signal, SIGINT);
  EXPECT_EQ(sum.steps, 200);  // one chunk
  EXPECT_EQ(sum.last_file, snapshot_path(opt.output_dir, "stopreq", 1));
}

}  // namespace
}  // namespace tillsim
