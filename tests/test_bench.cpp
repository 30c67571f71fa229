// `tillsim bench`: the packing it builds and the figures it prints (CPU backend, a small system).
#include <gtest/gtest.h>

#include <regex>
#include <sstream>

#include "gpu_test_support.h"
#include "tillsim/bench.h"
#include "tillsim/error.h"

namespace tillsim {
namespace {

std::string bench_output(BenchOptions o) {
  std::ostringstream out;
  EXPECT_EQ(run_bench(o, out), 0);
  return out.str();
}

BenchOptions small() {
  BenchOptions o;
  o.grains = 512;
  o.steps = 5;
  o.warmup = 2;
  o.backend = "cpu";
  return o;
}

TEST(Bench, DryRunPrintsItsFiguresAndAboutSixContactsPerGrain) {
  const std::string t = bench_output(small());
  std::smatch m;
  ASSERT_TRUE(std::regex_search(t, m,
                                std::regex("BENCH cpu (double|float) grains=(\\d+) steps=5 us_per_step=([0-9.]+) "
                                           "grain_steps_per_s=([0-9.e+]+) .* fluid=no sweeps=0")))
      << t;
  EXPECT_EQ(std::stoi(m[2]), 512);  // 8 x 8 x 8: the lattice the request rounds to
  EXPECT_GT(std::stod(m[3]), 0.0);
  // A dense jittered lattice: 6 face neighbours (plus walls at the bottom and top layer).
  ASSERT_TRUE(std::regex_search(t, m, std::regex("max_contacts  16 \\(seen (\\d+)\\)"))) << t;
  EXPECT_GE(std::stoi(m[1]), 6);
  EXPECT_LE(std::stoi(m[1]), 8);
}

TEST(Bench, FluidOptionSolvesThePressureEveryStep) {
  for (const char* solver : {"chebyshev", "jacobi"}) {
    BenchOptions o = small();
    o.fluid = 1;
    o.fluid_solver = solver;
    const std::string t = bench_output(o);
    std::smatch m;
    ASSERT_TRUE(std::regex_search(t, m, std::regex("fluid=yes sweeps=(\\d+)"))) << t;
    EXPECT_GT(std::stoi(m[1]), 0) << solver;
    EXPECT_NE(t.find(std::string("every 1 steps, ") + solver), std::string::npos) << t;
  }
}

TEST(Bench, CopiesRunAsAnEnsembleNextToTheSingleCopy) {
  BenchOptions o = small();
  o.copies = 3;
  const std::string t = bench_output(o);
  std::smatch m;
  ASSERT_TRUE(std::regex_search(t, m, std::regex("BENCH cpu \\S+ grains=512 steps=5 us_per_step=([0-9.]+) "))) << t;
  const double single_us = std::stod(m[1]);
  ASSERT_TRUE(std::regex_search(
      t, m,
      std::regex("ENSEMBLE cpu \\S+ grains=512 copies=3 steps=5 us_per_step=([0-9.]+) us_per_member_step=([0-9.]+) "
                 "grain_steps_per_s=([0-9.e+]+) single_grain_steps_per_s=([0-9.e+]+)")))
      << t;
  const double all_us = std::stod(m[1]), member_us = std::stod(m[2]);
  EXPECT_NEAR(member_us, all_us / 3, 0.01);
  EXPECT_NEAR(std::stod(m[3]), 3 * 512 / (all_us * 1e-6), 0.01 * std::stod(m[3]));
  EXPECT_GT(std::stod(m[4]), 0.0);
  EXPECT_GT(single_us, 0.0);
  EXPECT_NE(t.find("each ends in the single copy's state"), std::string::npos) << t;
  EXPECT_EQ(bench_output(small()).find("ENSEMBLE"), std::string::npos);  // one copy: the figures as before
}

// `tillsim bench --backend cuda --neighbour-list verlet`: the CUDA backend with the list (GPU only).
TEST(Bench, CudaVerletListRuns) {
  TILLSIM_REQUIRE_GPU();
  BenchOptions o = small();
  o.backend = "cuda";
  o.backend_options.neighbour_list = BackendOptions::NeighbourList::Verlet;
  const std::string t = bench_output(o);
  EXPECT_TRUE(std::regex_search(t, std::regex("BENCH cuda (double|float) grains=512 steps=5 us_per_step="))) << t;
  EXPECT_NE(t.find("Verlet list"), std::string::npos) << t;
}

TEST(Bench, BadOptionsAreRefused) {
  BenchOptions o = small();
  o.grains = 10;
  EXPECT_THROW(bench_output(o), InputError);
  o = small();
  o.fluid = 1;
  o.fluid_cell = 0.5;
  EXPECT_THROW(bench_output(o), InputError);
  o = small();
  o.fluid = 1;
  o.fluid_solver = "sor";
  EXPECT_THROW(bench_output(o), InputError);
  o = small();
  o.copies = 0;
  EXPECT_THROW(bench_output(o), InputError);
}

}  // namespace
}  // namespace tillsim
