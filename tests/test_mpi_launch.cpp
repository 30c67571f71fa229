// An MPI launcher's variables read into this process's rank and process count, and a build without
// MPI started as several processes refused in one line, by rank 0 only (each copy would otherwise
// run the whole command alone and write the same outputs).
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <fstream>
#include <iterator>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "mpi/launch.h"
#include "test_support.h"
#include "tillsim/format.h"

#ifndef TILLSIM_BIN
#error "TILLSIM_BIN (path of the tillsim program) must be defined by the build"
#endif

namespace tillsim {
namespace {

Launch launch_of(const std::map<std::string, std::string>& env) {
  return launch_from([&env](const char* name) -> const char* {
    const auto it = env.find(name);
    return it == env.end() ? nullptr : it->second.c_str();
  });
}

TEST(MpiLaunch, ALauncherSaysTheRankAndTheProcessCount) {
  const Launch alone = launch_of({{"HOME", "/root"}, {"SLURM_STEP_NUM_TASKS", "4"}});
  EXPECT_FALSE(alone.by_launcher);
  EXPECT_EQ(alone.size, 1);
  const Launch ompi = launch_of({{"OMPI_COMM_WORLD_SIZE", "4"}, {"OMPI_COMM_WORLD_RANK", "3"}});
  EXPECT_TRUE(ompi.by_launcher);
  EXPECT_EQ(ompi.rank, 3);
  EXPECT_EQ(ompi.size, 4);
  const Launch hydra = launch_of({{"PMI_SIZE", "2"}, {"PMI_RANK", "1"}});
  EXPECT_EQ(hydra.rank, 1);
  EXPECT_EQ(hydra.size, 2);
  const Launch srun = launch_of({{"PMIX_RANK", "2"}, {"SLURM_STEP_NUM_TASKS", "3"}});
  EXPECT_EQ(srun.rank, 2);
  EXPECT_EQ(srun.size, 3);
  const Launch one = launch_of({{"OMPI_COMM_WORLD_SIZE", "1"}, {"OMPI_COMM_WORLD_RANK", "0"}});
  EXPECT_TRUE(one.by_launcher);
  EXPECT_EQ(one.size, 1);
  const Launch garbled = launch_of({{"OMPI_COMM_WORLD_SIZE", "2x"}, {"PMI_SIZE", "-3"}});
  EXPECT_TRUE(garbled.by_launcher);
  EXPECT_EQ(garbled.size, 1);
}

TEST(MpiLaunch, SeveralProcessesWithoutMpiAreRefusedInOneLine) {
  EXPECT_EQ(refusal_without_mpi(launch_of({{"OMPI_COMM_WORLD_SIZE", "1"}})), "");
  const std::string why = refusal_without_mpi(launch_of({{"OMPI_COMM_WORLD_SIZE", "3"}}));
  EXPECT_EQ(why.find('\n'), std::string::npos);
  EXPECT_NE(why.find("built without MPI"), std::string::npos) << why;
  EXPECT_NE(why.find("as 3 processes"), std::string::npos) << why;
  EXPECT_NE(why.find("rebuild with -DTILLSIM_MPI=ON"), std::string::npos) << why;
  EXPECT_NE(why.find("run one process"), std::string::npos) << why;
}

// srun without PMI (--mpi=none, or a cluster whose default plugin sets nothing): SLURM says the step
// has several tasks, and no MPI launcher's variable is set. Each copy would run the whole command
// as one rank; every copy refuses, the first task (SLURM_PROCID 0) says why. A batch script's own
// environment (SLURM_NTASKS, SLURM_PROCID, no step variables) is one process and runs.
TEST(MpiLaunch, SrunWithoutPmiIsRefusedOnEveryTask) {
  const Launch copies = launch_of({{"SLURM_STEP_NUM_TASKS", "4"}, {"SLURM_NTASKS", "4"}, {"SLURM_PROCID", "3"}});
  EXPECT_FALSE(copies.by_launcher);
  EXPECT_EQ(copies.rank, 3);
  EXPECT_EQ(copies.srun_tasks, 4);
  for (bool mpi : {true, false}) {
    const std::string why = refusal_without_pmi(copies, mpi);
    EXPECT_EQ(why.find('\n'), std::string::npos) << why;
    EXPECT_NE(why.find("as one of 4 tasks"), std::string::npos) << why;
    EXPECT_NE(why.find("no PMI or PMIx"), std::string::npos) << why;
    EXPECT_NE(why.find("srun --mpi=pmix"), std::string::npos) << why;
    EXPECT_NE(why.find("srun --ntasks 1"), std::string::npos) << why;
    EXPECT_EQ(why.find("rebuild with -DTILLSIM_MPI=ON") != std::string::npos, !mpi) << why;
  }
  const Launch batch = launch_of({{"SLURM_NTASKS", "4"}, {"SLURM_PROCID", "0"}, {"SLURM_JOB_ID", "7"}});
  EXPECT_EQ(batch.srun_tasks, 0);
  EXPECT_EQ(refusal_without_pmi(batch, true), "");
  EXPECT_EQ(refusal_without_pmi(launch_of({{"SLURM_STEP_NUM_TASKS", "1"}, {"SLURM_PROCID", "0"}}), true), "");
  EXPECT_EQ(refusal_without_pmi(launch_of({{"SLURM_STEP_NUM_TASKS", "4x"}, {"SLURM_PROCID", "0"}}), true), "");
  const Launch pmix = launch_of({{"PMIX_RANK", "1"}, {"SLURM_STEP_NUM_TASKS", "4"}, {"SLURM_PROCID", "1"}});
  EXPECT_TRUE(pmix.by_launcher);
  EXPECT_EQ(pmix.srun_tasks, 0);
  EXPECT_EQ(refusal_without_pmi(pmix, true), "");
  const Launch pmi2 = launch_of({{"PMI_RANK", "1"}, {"PMI_SIZE", "4"}, {"SLURM_STEP_NUM_TASKS", "4"}});
  EXPECT_EQ(refusal_without_pmi(pmi2, true), "");
  const Launch unnumbered = launch_of({{"SLURM_STEP_NUM_TASKS", "2"}});  // no SLURM_PROCID: every copy says why
  EXPECT_EQ(unnumbered.rank, 0);
  EXPECT_NE(refusal_without_pmi(unnumbered, true), "");
}

// Runs `copies` copies of `tillsim run` on one input and output folder at once, each with the
// variables `env_of(copy)`; returns each copy's exit status and its output.
std::vector<std::pair<int, std::string>> run_copies(const std::filesystem::path& dir, int copies,
                                                    const std::function<std::string(int)>& env_of) {
  State s = test::settling_packing(5, 4, 4, 3);
  for (Real& r : s.grains.radius) r *= Real(0.9);  // no initial overlaps: a valid input, which a copy not refused runs
  s.name = "copies";
  s.params.dt = Real(0.07) * test::time_scale(s);
  s.time.file_dt = Real(100 * double(s.params.dt));
  s.time.t_end = Real(200 * double(s.params.dt));
  const std::string in = (dir / "copies.bin").string();
  write_state(s, in);
  std::string cmd;
  for (int copy = 0; copy < copies; ++copy)
    cmd += env_of(copy) + " " + TILLSIM_BIN + " run " + in + " --output-dir " + (dir / "out").string() + " > " +
           (dir / ("copy" + std::to_string(copy) + ".txt")).string() + " 2>&1; echo $? > " +
           (dir / ("copy" + std::to_string(copy) + ".rc")).string() + " & ";
  cmd += "wait";
  const int st = std::system(cmd.c_str());
  EXPECT_TRUE(WIFEXITED(st) && WEXITSTATUS(st) == 0) << cmd;
  auto text = [](const std::filesystem::path& p) {
    std::ifstream f(p);
    return std::string{std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
  };
  std::vector<std::pair<int, std::string>> out;
  for (int copy = 0; copy < copies; ++copy) {
    const std::string rc = text(dir / ("copy" + std::to_string(copy) + ".rc"));
    out.emplace_back(rc.empty() ? -1 : std::stoi(rc), text(dir / ("copy" + std::to_string(copy) + ".txt")));
  }
  return out;
}

// The program as `srun --mpi=none --ntasks 3` starts it: no copy runs, the first says why in one
// line and the others print nothing (exit status 2 on each), so no output is written.
TEST(MpiLaunch, SrunWithoutPmiStartedAsThreeTasksRefusesToRun) {
  namespace fs = std::filesystem;
  const fs::path dir = test::fresh_dir("mpi_launch_srun");
  const auto copies = run_copies(dir, 3, [](int copy) {
    return "env -u OMPI_COMM_WORLD_SIZE -u PMIX_RANK -u PMI_RANK -u PMI_SIZE SLURM_STEP_NUM_TASKS=3 SLURM_NTASKS=3 "
           "SLURM_PROCID=" +
           std::to_string(copy);
  });
  for (size_t copy = 0; copy < copies.size(); ++copy) {
    const auto& [rc, out] = copies[copy];
    EXPECT_EQ(rc, 2) << "copy " << copy << ": " << out;
    if (copy == 0) {
      EXPECT_EQ(out.rfind("tillsim: error: srun started this tillsim as one of 3 tasks", 0), 0u) << out;
#if defined(TILLSIM_HAVE_MPI)
      EXPECT_EQ(out.find("built without MPI"), std::string::npos) << out;
#else
      EXPECT_NE(out.find("built without MPI: rebuild with -DTILLSIM_MPI=ON"), std::string::npos) << out;
#endif
    }
    EXPECT_EQ(std::count(out.begin(), out.end(), '\n'), copy == 0 ? 1 : 0) << "copy " << copy << ": " << out;
  }
  EXPECT_FALSE(fs::exists(dir / "out")) << "a refused copy wrote outputs";
  fs::remove_all(dir);
}

// The program itself, as an MPI launcher would start two copies of it (the variables set; a
// build with MPI would try to reach the launcher, so only a build without MPI runs this).
TEST(MpiLaunch, ABuildWithoutMpiStartedAsTwoProcessesRefusesToRun) {
#if defined(TILLSIM_HAVE_MPI)
  GTEST_SKIP() << "a build with MPI: mpiexec runs the decomposed program (test_mpi_decomposition)";
#else
  namespace fs = std::filesystem;
  const fs::path dir = test::fresh_dir("mpi_launch");
  State s = test::settling_packing(3, 3, 3, 2);
  s.name = "copies";
  const std::string in = (dir / "copies.bin").string();
  write_state(s, in);
  for (int rank : {0, 1}) {
    const fs::path log = dir / ("rank" + std::to_string(rank) + ".txt");
    const std::string cmd = "OMPI_COMM_WORLD_SIZE=2 OMPI_COMM_WORLD_RANK=" + std::to_string(rank) + " " + TILLSIM_BIN +
                            " run " + in + " --output-dir " + (dir / "out").string() + " > " + log.string() + " 2>&1";
    const int st = std::system(cmd.c_str());
    ASSERT_TRUE(WIFEXITED(st)) << cmd;
    EXPECT_EQ(WEXITSTATUS(st), 2) << cmd;
    std::ifstream f(log);
    const std::string out{std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
    if (rank == 0) {
      EXPECT_EQ(out.rfind("tillsim: error: this tillsim was built without MPI", 0), 0u) << out;
    }
    EXPECT_EQ(std::count(out.begin(), out.end(), '\n'), rank == 0 ? 1 : 0) << out;
  }
  EXPECT_FALSE(fs::exists(dir / "out")) << "a refused copy wrote outputs";
  fs::remove_all(dir);
#endif
}

}  // namespace
}  // namespace tillsim
