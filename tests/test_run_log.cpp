// The run log NAME.log.tsv: its columns, the values of a row, the cadence, and a continued run
// that appends without writing a step twice.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>

#include "run_support.h"
#include "test_support.h"
#include "tillsim/driver.h"
#include "tillsim/run/run_log.h"

namespace tillsim {
namespace {

std::vector<std::string> lines_of(const std::string& path) {
  std::ifstream f(path);
  std::vector<std::string> out;
  std::string l;
  while (std::getline(f, l)) out.push_back(l);
  return out;
}

std::vector<std::string> fields(const std::string& line) {
  std::vector<std::string> out;
  std::stringstream ss(line);
  std::string f;
  while (std::getline(ss, f, '\t')) out.push_back(f);
  return out;
}

std::vector<int64_t> steps_of(const std::vector<std::string>& lines) {
  std::vector<int64_t> out;
  for (size_t i = 1; i < lines.size(); ++i) out.push_back(std::stoll(fields(lines[i])[0]));
  return out;
}

// One resting grain on the bottom plane under a stress-controlled top wall far above it.
State one_grain(const std::string& name, int64_t steps_to_end) {
  const double r = 0.01;
  State s = test::empty_state({0, 0, 0}, test::v3(8 * r, 8 * r, 12 * r), true);
  s.params.material.E = Real(1e6);
  s.params.gravity = test::v3(0, 0, -9.81);
  s.params.bottom_wall = 1;
  s.params.top.mode = int32_t(TopWallMode::kFixed);
  s.params.top.z = Real(10 * r);
  test::add_grain(s, test::v3(4 * r, 4 * r, 3 * r), Real(r));
  s.params.dt = Real(0.07) * test::time_scale(s);
  s.time.file_dt = Real(double(steps_to_end) * double(s.params.dt));
  s.time.t_end = Real(double(steps_to_end) * double(s.params.dt));
  s.name = name;
  return s;
}

TEST(RunLog, HeaderNamesEveryColumnWithItsUnit) {
  const std::vector<std::string> h = fields(run_log_header());
  const std::vector<std::string> want = {"step[-]",         "t[s]",           "ke_trans[J]",       "ke_rot[J]",
                                         "wall_z[m]",       "wall_vz[m/s]",   "wall_force[N]",     "wall_stress[Pa]",
                                         "porosity[-]",     "coordination[-]", "fluid_sweeps[-]",  "fluid_residual[-]",
                                         "wall_s_per_step[s]"};
  EXPECT_EQ(h, want);
  EXPECT_EQ(fields(format_run_log_row(RunLogRow{})).size(), want.size());
}

TEST(RunLog, RowOfKnownGrains) {
  State s = test::empty_state({0, 0, 0}, test::v3(1, 2, 4), true);
  s.params.material.rho_s = Real(1000);
  test::add_grain(s, test::v3(0.5, 0.5, 0.5), Real(0.1), test::v3(1, 2, 2), kFlagFree, test::v3(0, 0, 3));
  test::add_grain(s, test::v3(0.5, 1.5, 0.5), Real(0.2), test::v3(0, 0, 0));
  s.history.clear_for(2);
  s.history.partner = {1, kWallPartnerBase, 0};  // one grain-grain contact (two copies), one wall
  s.history.dx = s.history.dy = s.history.dz = {0, 0, 0};
  s.history.offset = {0, 2, 3};
  BackendStatus st;
  st.step = 42;
  st.t = Real(0.5);
  st.top.mode = int32_t(TopWallMode::kStress);
  st.top.z = Real(2);
  st.top.vz = Real(-0.25);
  st.top.force = Real(100);
  const RunLogRow r = measure_run_log_row(s, st);
  const double m0 = 1000 * 4.0 / 3.0 * M_PI * 1e-3;
  // Measured in double from the stored Reals; the radii 0.1 and 0.2 m are within eps/2 of their
  // decimal values (relative; the other inputs are exact), so r^3 within 3 eps/2 and r^5 within
  // 5 eps/2; double's own rounding adds a few of its epsilons.
  const double eps = std::numeric_limits<Real>::epsilon(), eps_d = std::numeric_limits<double>::epsilon();
  const double ke = 0.5 * m0 * 9.0, ke_rot = 0.5 * 0.4 * m0 * 0.01 * 9.0;
  EXPECT_EQ(r.step, 42);
  EXPECT_DOUBLE_EQ(r.t, 0.5);
  EXPECT_NEAR(r.ke_translational, ke, ke * (1.5 * eps + 8 * eps_d));
  EXPECT_NEAR(r.ke_rotational, ke_rot, ke_rot * (2.5 * eps + 10 * eps_d));
  EXPECT_DOUBLE_EQ(r.wall_z, 2);
  EXPECT_DOUBLE_EQ(r.wall_vz, -0.25);
  EXPECT_DOUBLE_EQ(r.wall_force, 100);
  EXPECT_DOUBLE_EQ(r.wall_stress, 50);  // 100 N on 1 m x 2 m
  const double v = 4.0 / 3.0 * M_PI * (1e-3 + 8e-3);
  EXPECT_NEAR(r.porosity, 1 - v / (2 * 2), v / (2 * 2) * (1.5 * eps + 12 * eps_d));  // box below the wall: 1 x 2 x 2 m
  EXPECT_DOUBLE_EQ(r.coordination, 1.0);  // two grain-grain history entries over two grains
  EXPECT_EQ(r.fluid_sweeps, 0);
  st.top.mode = int32_t(TopWallMode::kNone);
  EXPECT_TRUE(std::isnan(measure_run_log_row(s, st).wall_z));
}

TEST(RunLog, DefaultCadenceGivesAtMostAboutFiveHundredRowsOnChunkEnds) {
  State s = one_grain("d", 1000);
  EXPECT_EQ(default_run_log_every(s), 200);
  s.time.t_end = Real(1e7 * double(s.params.dt));
  const int64_t every = default_run_log_every(s);
  EXPECT_EQ(every % 200, 0);
  EXPECT_LE(1e7 / double(every), 500.0);
  EXPECT_GT(1e7 / double(every), 250.0);
}

TEST(RunLog, ARunWritesARowEveryNStepsAndAContinuedRunAppendsWithoutDuplicates) {
  const auto dir = test::fresh_dir("run_log_continue");
  State s = one_grain("cont", 1000);
  RunOptions opt = test::cpu_run_options(s, dir);
  opt.log_every = 150;
  const RunSummary first = run_simulation(opt);
  const std::string path = run_log_path(opt.output_dir, "cont");
  std::vector<std::string> lines = lines_of(path);
  ASSERT_FALSE(lines.empty()) << path;
  EXPECT_EQ(lines[0], run_log_header());
  EXPECT_EQ(steps_of(lines), (std::vector<int64_t>{0, 150, 300, 450, 600, 750, 900, 1000}));
  const std::vector<std::string> row = fields(lines[2]);
  EXPECT_NEAR(std::stod(row[1]), 150 * double(s.params.dt), 1e-13 * 150 * double(s.params.dt));
  // The fixed wall, written with 15 significant digits (%.15g: within 5e-15 of it, relative; a
  // float's double value has more digits than that).
  EXPECT_NEAR(std::stod(row[4]), double(s.params.top.z), 5e-15 * std::fabs(double(s.params.top.z)));
  EXPECT_GT(std::stod(row[2]), 0.0);  // the grain falls

  // Continue from the last snapshot to twice the end time: the rows go on from step 1000.
  opt.input = first.last_file;
  opt.t_end = 2 * double(s.time.t_end);
  run_simulation(opt);
  lines = lines_of(path);
  EXPECT_EQ(steps_of(lines), (std::vector<int64_t>{0, 150, 300, 450, 600, 750, 900, 1000, 1050, 1200, 1350, 1500,
                                                   1650, 1800, 1950, 2000}));
  // Continuing from snapshot 0 (step 0, but file index 1: a continued run) over the later
  // snapshots (--overwrite) replaces the later rows.
  opt.input = snapshot_path(opt.output_dir, "cont", 0);
  opt.existing = ExistingOutputs::kOverwrite;
  opt.t_end = 300 * double(s.params.dt);
  run_simulation(opt);
  EXPECT_EQ(steps_of(lines_of(path)), (std::vector<int64_t>{0, 150, 300}));
}

TEST(RunLog, TheProgressLineEndsWithTheLastRowsNumbers) {
  const auto dir = test::fresh_dir("run_log_progress");
  RunOptions opt = test::cpu_run_options(one_grain("prog", 400), dir);
  opt.log_every = 200;
  opt.quiet = false;
  opt.progress_interval_s = 0;  // a line after every chunk
  ::testing::internal::CaptureStderr();
  run_simulation(opt);
  const std::string err = ::testing::internal::GetCapturedStderr();
  EXPECT_NE(err.find("steps/s  ETA 0:00:00  KE "), std::string::npos) << err;
  EXPECT_NE(err.find(" J  porosity 0.9"), std::string::npos) << err;
  EXPECT_NE(err.find("  wall z 0.1 m  0 Pa"), std::string::npos) << err;  // the fixed wall at 10 r
}

TEST(RunLog, ZeroTurnsItOff) {
  const auto dir = test::fresh_dir("run_log_off");
  RunOptions opt = test::cpu_run_options(one_grain("off", 400), dir);
  opt.log_every = 0;
  run_simulation(opt);
  EXPECT_FALSE(std::filesystem::exists(run_log_path(opt.output_dir, "off")));
}

}  // namespace
}  // namespace tillsim
