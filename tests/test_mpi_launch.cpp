// An MPI launcher's variables read into this process's rank and process count, and a build without
// MPI started as several processes refused in one line, by rank 0 only (each copy would otherwise
// run the whole command alone and write the same outputs).
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <string>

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
