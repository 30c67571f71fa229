// The safety of a run's outputs: the lock on a run's name in its output folder, the files of a
// name, an earlier series refused, continued or overwritten, a final status on every exit, a
// finished run invoked again, and the end and progress lines of a stopped run.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <functional>
#include <fstream>
#include <sstream>

#include "run_support.h"
#include "state_compare.h"
#include "test_support.h"
#include "tillsim/error.h"
#include "tillsim/run.h"

namespace tillsim {
namespace {

namespace fs = std::filesystem;

std::string read_text(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream t;
  t << in.rdbuf();
  return t.str();
}

// The "key value" lines of a status file.
std::string status_value(const std::string& path, const std::string& key) {
  std::istringstream in(read_text(path));
  for (std::string line; std::getline(in, line);)
    if (line.compare(0, key.size() + 1, key + " ") == 0) return line.substr(key.size() + 1);
  return "<no " + key + ">";
}

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const InputError& e) {
    return std::string("InputError: ") + e.what();
  } catch (const RunError& e) {
    return std::string("RunError: ") + e.what();
  }
  return "";
}

// A short run of a settling packing: 1000 steps, a snapshot every 200.
RunOptions settling_run(const std::string& tag, const std::string& name = "safe") {
  State s = test::settling_packing(5, 4, 4, 3);
  for (Real& r : s.grains.radius) r *= Real(0.9);  // no initial overlaps (a valid fresh input)
  s.name = name;
  s.params.dt = Real(0.07) * test::time_scale(s);
  s.time.file_dt = Real(200 * double(s.params.dt));
  s.time.t_end = Real(1000 * double(s.params.dt));
  return test::cpu_run_options(s, test::fresh_dir(tag));
}

std::vector<std::string> names_in(const std::string& dir) {
  std::vector<std::string> n;
  for (const auto& e : fs::directory_iterator(dir)) n.push_back(e.path().filename().string());
  std::sort(n.begin(), n.end());
  return n;
}

TEST(OutputLock, ASecondLockOfANameIsRefusedNamingTheHolder) {
  const auto dir = test::fresh_dir("safety_lock");
  {
    OutputLock a(dir.string(), "x");
    EXPECT_EQ(a.note(), "");
    EXPECT_TRUE(fs::exists(a.path()));
    const std::string e = error_of([&] { OutputLock b(dir.string(), "x"); });
    EXPECT_NE(e.find("InputError: "), std::string::npos) << e;
    EXPECT_NE(e.find("pid " + std::to_string(getpid())), std::string::npos) << e;
    EXPECT_NE(e.find("x.lock"), std::string::npos) << e;
    OutputLock other(dir.string(), "x.y");  // another name: its own lock
  }
  EXPECT_FALSE(fs::exists(dir / "x.lock"));  // released and removed
  OutputLock again(dir.string(), "x");
  EXPECT_EQ(again.note(), "");
}

TEST(OutputLock, TheLockFileOfARunThatDiedIsTakenOverNamingIt) {
  const auto dir = test::fresh_dir("safety_stale");
  std::ofstream(dir / "x.lock") << "424242 deadhost\n";  // what a killed run leaves
  OutputLock a(dir.string(), "x");
  EXPECT_NE(a.note().find("pid 424242 on host deadhost"), std::string::npos) << a.note();
  EXPECT_EQ(read_text(dir / "x.lock").substr(0, std::to_string(getpid()).size() + 1), std::to_string(getpid()) + " ");
}

TEST(RunOutputs, TheFilesOfANameAreFoundByTheirExactNames) {
  const auto dir = test::fresh_dir("safety_files");
  for (const char* f : {"a.output00000.bin", "a.output00012.bin", "a.output00003.bin.tmp", "a.status", "a.status.tmp",
                        "a.crash.bin", "a.grains.pvd", "a.grains.00012.vtu", "a.walls.00003.vtp.tmp",
                        "a.b.output00001.bin", "a.b.status", "a.outputx.bin", "a.lock", "a.bin", "ab.status"})
    std::ofstream(dir / f) << "x";
  std::vector<std::string> got;
  for (const RunOutputFile& f : list_run_outputs(dir.string(), "a"))
    got.push_back(fs::path(f.path).filename().string() + ":" + std::to_string(f.index) + (f.snapshot ? "s" : "") +
                  (f.partial ? "p" : ""));
  std::sort(got.begin(), got.end());
  const std::vector<std::string> want = {"a.crash.bin:-1",
                                         "a.grains.00012.vtu:12",
                                         "a.grains.pvd:-1",
                                         "a.output00000.bin:0s",
                                         "a.output00003.bin.tmp:3sp",
                                         "a.output00012.bin:12s",
                                         "a.status.tmp:-1p",
                                         "a.status:-1",
                                         "a.walls.00003.vtp.tmp:3p"};
  EXPECT_EQ(got, want);
  EXPECT_EQ(fs::path(newest_snapshot(dir.string(), "a")).filename(), "a.output00012.bin");
  EXPECT_EQ(newest_snapshot(dir.string(), "none"), "");
  EXPECT_NE(remove_partial_outputs(dir.string(), "a").find("a.output00003.bin.tmp"), std::string::npos);
  EXPECT_FALSE(fs::exists(dir / "a.status.tmp"));
  EXPECT_TRUE(fs::exists(dir / "a.b.status"));
  EXPECT_EQ(remove_partial_outputs(dir.string(), "a"), "");
}

TEST(Run, AnEarlierSeriesIsRefusedContinuedOrOverwrittenButNeverMixed) {
  RunOptions opt = settling_run("safety_series");
  const RunSummary full = run_simulation(opt);
  const std::string last = snapshot_path(opt.output_dir, "safe", 5);
  ASSERT_EQ(full.last_file, last);
  const State uninterrupted = read_state(last);

  const std::string e = error_of([&] { run_simulation(opt); });
  EXPECT_EQ(e.rfind("InputError: ", 0), 0u) << e;
  for (const char* w : {"safe.output00000.bin", "--continue", "--overwrite"})
    EXPECT_NE(e.find(w), std::string::npos) << e;

  // An earlier end, overwriting: only this run's snapshots 0..2 are left.
  opt.existing = ExistingOutputs::kOverwrite;
  opt.t_end = 400 * double(read_state(opt.input).params.dt);
  run_simulation(opt);
  EXPECT_EQ(names_in(opt.output_dir), (std::vector<std::string>{"safe.log.tsv", "safe.output00000.bin",
                                                                "safe.output00001.bin", "safe.output00002.bin",
                                                                "safe.status"}));
  // Carried on from the newest: the uninterrupted run's bits.
  opt.existing = ExistingOutputs::kContinue;
  opt.t_end = double(uninterrupted.time.t_end);  // (the snapshots keep the earlier end they were run to)
  const RunSummary cont = run_simulation(opt);
  EXPECT_EQ(cont.last_file, last);
  test::expect_states_equal(read_state(last), uninterrupted, "continued");
  EXPECT_EQ(status_value(opt.output_dir + "/safe.status", "state"), "finished (t_end)");
}

TEST(Run, AFinishedRunInvokedAgainSaysSoAndTouchesNothing) {
  RunOptions opt = settling_run("safety_finished");
  const RunSummary first = run_simulation(opt);
  const std::string status = read_text(opt.output_dir + "/safe.status");
  ASSERT_NE(status.find("last_file " + first.last_file), std::string::npos);
  for (int how = 0; how < 2; ++how) {
    RunOptions again = opt;
    if (how == 0) again.input = first.last_file;  // the newest snapshot, as a resubmitted job passes it
    if (how == 1) again.existing = ExistingOutputs::kContinue;
    const RunSummary sum = run_simulation(again);
    EXPECT_TRUE(sum.already_finished);
    EXPECT_EQ(sum.steps, 0);
    EXPECT_EQ(read_text(opt.output_dir + "/safe.status"), status);
    EXPECT_EQ(names_in(opt.output_dir).size(), 8u);  // 6 snapshots, the status and the run log
  }
}

TEST(Run, ASnapshotThatCannotBeWrittenFailsTheRunAndTheStatusSaysSo) {
  RunOptions opt = settling_run("safety_fail");
  fs::create_directories(opt.output_dir);
  // Snapshot 2's name taken by a folder: its rename fails, as on a full or broken disk.
  fs::create_directories(snapshot_path(opt.output_dir, "safe", 2));
  const std::string e = error_of([&] { run_simulation(opt); });
  EXPECT_EQ(e.rfind("RunError: ", 0), 0u) << e;
  const std::string st = opt.output_dir + "/safe.status";
  EXPECT_EQ(status_value(st, "state").rfind("failed: ", 0), 0u) << read_text(st);
  EXPECT_NE(status_value(st, "state").find("safe.output00002.bin"), std::string::npos) << read_text(st);
  EXPECT_EQ(status_value(st, "last_file"), snapshot_path(opt.output_dir, "safe", 1));
  EXPECT_FALSE(fs::exists(snapshot_path(opt.output_dir, "safe", 2) + ".tmp"));
  EXPECT_FALSE(fs::exists(opt.output_dir + "/safe.lock"));
}

TEST(StatusFile, WhenNoNewFileCanBeMadeTheOldOneIsRewrittenInPlace) {
  const auto dir = test::fresh_dir("safety_status");
  State s = test::empty_state({0, 0, 0}, test::v3(1, 1, 1), true);
  s.time.t_end = Real(2);
  const StatusFile f(dir.string(), "x", "cpu");
  f.write(s, "out/x.output00001.bin", "running");
  fs::create_directories(f.path() + ".tmp");  // the temporary file cannot be made (as on a full disk)
  f.write(s, "out/x.output00001.bin", "failed: no space left on device");
  EXPECT_EQ(status_value(f.path(), "state"), "failed: no space left on device");
  EXPECT_EQ(read_text(f.path()), f.text(s, "out/x.output00001.bin", "failed: no space left on device"));
  const StatusFile none((dir / "missing").string(), "x", "cpu");
  EXPECT_THROW(none.write(s, "", "running"), RunError);
}

TEST(Progress, TheEndLineOfAStoppedRunDoesNotCallItFinished) {
  RunSummary sum;
  sum.stop_reason = "signal";
  sum.signal = 15;
  EXPECT_EQ(run_end_state(sum), "stopped (signal)");
  EXPECT_EQ(run_end_text(sum, 1.0).rfind("tillsim: stopped (signal) at t = 1 s", 0), 0u) << run_end_text(sum, 1.0);
  sum = RunSummary{};
  sum.stop_reason = "wall limit";
  EXPECT_EQ(run_end_state(sum), "stopped (wall limit)");
  sum.stop_reason = "strain rate";
  EXPECT_EQ(run_end_state(sum), "finished (strain rate)");
  sum.stop_reason = "t_end";
  EXPECT_EQ(run_end_state(sum), "finished (t_end)");
}

TEST(Progress, TheEtaSaysWhenAStopCriterionMayEndTheRunSooner) {
  EXPECT_EQ(progress_text(1, 4, 100, 30, false), "t = 1 s ( 25.0%)  100 steps/s  ETA 0:00:30");
  EXPECT_EQ(progress_text(1, 4, 100, 30, true),
            "t = 1 s ( 25.0%)  100 steps/s  ETA 0:00:30 at the latest (the stop criterion may end the run sooner)");
}

// A chunk's warning counts its unconverged solves and does not pass the last solve's figures off
// as those of an unconverged one: here the chunk's last solve converged (0 in a row).
TEST(Progress, TheUnconvergedWarningCountsTheChunksSolvesAndNamesTheLastOneAsSuch) {
  BackendStatus st;
  st.step = 500;
  st.fluid_unconverged_total = 7;
  st.fluid_unconverged_run = 0;
  st.fluid_residual = Real(2e-9);
  st.fluid_iterations = 40;
  EXPECT_EQ(fluid_unconverged_warning(st, 4),
            "tillsim: warning: the fluid pressure solve did not converge in 3 fluid steps up to step 500 (7 so far, "
            "0 in a row at its end); the last solve: scaled residual 2e-09 after 40 sweeps");
  st.fluid_unconverged_run = 1;
  EXPECT_NE(fluid_unconverged_warning(st, 6).find("in 1 fluid step up to step 500 (7 so far, 1 in a row"),
            std::string::npos);
}

}  // namespace
}  // namespace tillsim
