// The snapshot schedule through the driver: outputs fall on the multiples of time/file_dt. A run
// that ends between two of them (an end time off the grid, or a wall-limit or signal stop) writes
// an extra snapshot; the run continued from it must keep the schedule, not skip the next output
// (it did: the extra file took the next number, and the number was the schedule).
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "run_support.h"
#include "test_support.h"
#include "tillsim/format.h"

namespace tillsim {
namespace {

std::vector<double> snapshot_times(const std::string& out, const std::string& name, int64_t from, int64_t to) {
  std::vector<double> t;
  for (int64_t i = from; i <= to; ++i) t.push_back(double(read_state(snapshot_path(out, name, i)).time.t));
  return t;
}

State falling_grains() {  // eight grains falling onto the bottom plane
  const double r = 0.01;
  State s = test::empty_state({0, 0, 0}, test::v3(8 * r, 8 * r, 12 * r), true);
  s.params.material.E = Real(1e6);
  s.params.gravity = test::v3(0, 0, -9.81);
  s.params.bottom_wall = 1;
  for (int k = 0; k < 2; ++k)
    for (int j = 0; j < 2; ++j)
      for (int i = 0; i < 2; ++i)
        test::add_grain(s, test::v3((4 * i + 2) * r, (4 * j + 2) * r, (3 * k + 1.5) * r), Real(r));
  s.params.dt = Real(0.07) * test::time_scale(s);
  s.name = "sched";
  return s;
}

TEST(SnapshotSchedule, ARunContinuedFromAnOffGridSnapshotKeepsTheSchedule) {
  State s = falling_grains();
  const double dt = double(s.params.dt), fdt = 20 * dt;
  s.time.file_dt = Real(fdt);
  s.time.t_end = Real(30 * dt);  // between the outputs at 20 dt and 40 dt
  const auto dir = test::fresh_dir("snapshot_schedule");
  RunOptions opt = test::cpu_run_options(s, dir);
  const RunSummary first = run_simulation(opt);
  EXPECT_EQ(first.last_file, snapshot_path(opt.output_dir, "sched", 2));  // 0, 20 dt, then 30 dt
  opt.input = first.last_file;
  opt.t_end = 80 * dt;
  const RunSummary second = run_simulation(opt);
  // 40, 60 and 80 dt: none skipped, numbered on after the off-grid file
  EXPECT_EQ(second.last_file, snapshot_path(opt.output_dir, "sched", 5));
  const std::vector<double> t = snapshot_times(opt.output_dir, "sched", 0, 5);
  const std::vector<double> want = {0, fdt, 30 * dt, 2 * fdt, 3 * fdt, 4 * fdt};
  ASSERT_EQ(t.size(), want.size());
  for (size_t i = 0; i < t.size(); ++i) EXPECT_NEAR(t[i], want[i], 0.01 * dt) << "snapshot " << i;
}

// A snapshot interval of 1.2 steps: each output lands up to a step after its time, and the next
// one is still written (one file per multiple of file_dt, none skipped).
TEST(SnapshotSchedule, AnIntervalShorterThanTwoStepsWritesEveryOutput) {
  State s = falling_grains();
  const double dt = double(s.params.dt), fdt = 1.2 * dt;
  s.time.file_dt = Real(fdt);
  s.time.t_end = Real(12 * dt);  // = 10 file_dt
  const auto dir = test::fresh_dir("snapshot_schedule_short");
  const RunSummary sum = run_simulation(test::cpu_run_options(s, dir));
  EXPECT_EQ(sum.last_file, snapshot_path((dir / "out").string(), "sched", 10));
  const std::vector<double> t = snapshot_times((dir / "out").string(), "sched", 0, 10);
  for (size_t k = 1; k < t.size(); ++k) {  // snapshot k: the first step at or after k file_dt
    EXPECT_GE(t[k], k * fdt - 0.5 * dt) << "snapshot " << k;
    EXPECT_LT(t[k], k * fdt + dt) << "snapshot " << k;
  }
}

}  // namespace
}  // namespace tillsim
