// The names of the backend options (the CLI flags' values): every value prints and parses back,
// and a bad name is an InputError naming the flag and every accepted value.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#if defined(_OPENMP)
#include <omp.h>
#endif

#include "gpu_test_support.h"
#include "tillsim/backend.h"
#include "tillsim/backend_options.h"
#include "tillsim/error.h"

namespace tillsim {
namespace {

using Gather = BackendOptions::Gather;
using FluidSolve = BackendOptions::FluidSolve;
using WatchdogScan = BackendOptions::WatchdogScan;
using NeighbourList = BackendOptions::NeighbourList;

bool has(const std::string& m, const std::string& s) { return m.find(s) != std::string::npos; }

TEST(BackendOptions, DefaultsAreTheAutomaticChoices) {
  const BackendOptions o;
  EXPECT_EQ(o.device, 0);
  EXPECT_EQ(o.gather, Gather::Auto);
  EXPECT_EQ(o.fluid_solve, FluidSolve::Auto);
  EXPECT_TRUE(o.graphs);
  EXPECT_EQ(o.watchdog_scan, WatchdogScan::Device);
  EXPECT_EQ(o.memory_limit_bytes, 0u);
  EXPECT_EQ(o.threads, 0);
  EXPECT_EQ(o.neighbour_list, NeighbourList::Cells);  // the cell walk: the CUDA backend's bits
  EXPECT_EQ(o.skin, 0.1);
}

TEST(BackendOptions, EveryNameParsesBackToItsValue) {
  for (Gather g : {Gather::Auto, Gather::Thread, Gather::Warp, Gather::Lanes16, Gather::Lanes8})
    EXPECT_EQ(parse_gather(to_string(g)), g) << to_string(g);
  for (FluidSolve f : {FluidSolve::Auto, FluidSolve::Shared, FluidSolve::Block, FluidSolve::Sweeps})
    EXPECT_EQ(parse_fluid_solve(to_string(f)), f) << to_string(f);
  for (WatchdogScan w : {WatchdogScan::Device, WatchdogScan::Host})
    EXPECT_EQ(parse_watchdog_scan(to_string(w)), w) << to_string(w);
  EXPECT_EQ(to_string(Gather::Lanes8), "lanes8");
  EXPECT_EQ(to_string(FluidSolve::Sweeps), "sweeps");
  EXPECT_EQ(to_string(WatchdogScan::Host), "host");
}

// The message of parsing `name` with `parse`, "" when it parsed.
template <class Parse>
std::string error_of(Parse parse, const std::string& name) {
  try {
    parse(name);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(BackendOptions, BadNameNamesTheFlagAndTheAcceptedValues) {
  const std::string g = error_of(parse_gather, "lane8");
  EXPECT_TRUE(has(g, "--gather 'lane8'")) << g;
  EXPECT_TRUE(has(g, "auto, thread, warp, lanes16, lanes8")) << g;
  const std::string f = error_of(parse_fluid_solve, "Shared");  // names are case-sensitive
  EXPECT_TRUE(has(f, "--fluid-solve 'Shared'")) << f;
  EXPECT_TRUE(has(f, "auto, shared, block, sweeps")) << f;
  const std::string w = error_of(parse_watchdog_scan, "");
  EXPECT_TRUE(has(w, "--watchdog-scan ''")) << w;
  EXPECT_TRUE(has(w, "device, host")) << w;
  EXPECT_EQ(gather_names(), "auto, thread, warp, lanes16, lanes8");
  EXPECT_EQ(fluid_solve_names(), "auto, shared, block, sweeps");
  EXPECT_EQ(watchdog_scan_names(), "device, host");
}

// make_backend keeps its short form, and the CPU backend takes options meant for the CUDA one.
TEST(BackendOptions, MakeBackendTakesOptions) {
  EXPECT_EQ(make_backend("cpu")->name(), "cpu");
  BackendOptions o;
  o.gather = Gather::Warp;
  o.fluid_solve = FluidSolve::Sweeps;
  o.graphs = false;
  o.watchdog_scan = WatchdogScan::Host;
  EXPECT_EQ(make_backend("cpu", o)->name(), "cpu");
  EXPECT_THROW(make_backend("gpu", o), InputError);
}

// The CPU backend runs its loops on BackendOptions::threads and leaves the program's OpenMP
// setting as it found it.
TEST(BackendOptions, ThreadsReachTheCpuBackendOnly) {
#if defined(_OPENMP)
  const int before = omp_get_max_threads();
  BackendOptions o;
  o.threads = before + 2;
  const auto b = make_backend("cpu", o);
  EXPECT_EQ(b->description(), std::to_string(before + 2) + " OpenMP threads");
  EXPECT_EQ(omp_get_max_threads(), before);
  o.threads = 0;  // OpenMP's own choice
  EXPECT_EQ(make_backend("cpu", o)->description(),
            std::to_string(before) + " OpenMP thread" + (before == 1 ? "" : "s"));
#else
  GTEST_SKIP() << "built without OpenMP";
#endif
}

TEST(BackendOptions, NeighbourListNamesAndBadNames) {
  for (NeighbourList l : {NeighbourList::Cells, NeighbourList::Verlet})
    EXPECT_EQ(parse_neighbour_list(to_string(l)), l) << to_string(l);
  EXPECT_EQ(neighbour_list_names(), "cells, verlet");
  try {
    parse_neighbour_list("verlett");
    FAIL() << "no error for 'verlett'";
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()), "--neighbour-list 'verlett': use one of cells, verlet");
  }
}

// A skin outside (0, 1] or not a number is refused by the flag and by make_backend, one line each.
TEST(BackendOptions, BadSkinIsRefused) {
  EXPECT_EQ(skin_problem(0.1), "");
  EXPECT_EQ(skin_problem(1.0), "");
  for (double bad : {0.0, -0.1, 1.5, std::nan(""), HUGE_VAL}) {
    const std::string why = skin_problem(bad);
    EXPECT_TRUE(has(why, "--skin") && has(why, "(0, 1]") && !has(why, "\n")) << bad << ": " << why;
    BackendOptions o;
    o.neighbour_list = NeighbourList::Verlet;
    o.skin = bad;
    EXPECT_THROW(make_backend("cpu", o), InputError) << bad;
  }
  BackendOptions cells;  // the cell walk does not read the skin
  cells.skin = 0;
  EXPECT_EQ(make_backend("cpu", cells)->name(), "cpu");
}

// Both backends take the Verlet list: the CUDA backend (where there is a usable GPU) says so in its
// description; in a build without CUDA the refusal is about CUDA, not the list; auto takes it too.
TEST(BackendOptions, BothBackendsTakeTheVerletList) {
  BackendOptions o;
  o.neighbour_list = NeighbourList::Verlet;
  std::string why;
  if (test::gpu_usable(&why)) {
    const auto b = make_backend("cuda", o);
    EXPECT_TRUE(has(b->description(), "Verlet list")) << b->description();
  } else {
    try {
      make_backend("cuda", o);
      FAIL() << "a CUDA backend without a usable GPU";
    } catch (const RunError& e) {
      EXPECT_FALSE(has(e.what(), "--neighbour-list")) << e.what();
    }
  }
  const auto a = make_backend("auto", o);
  EXPECT_TRUE(has(a->description(), "Verlet list")) << a->description();
}

// A run over several MPI ranks is the CPU backend with the Verlet list: other choices are refused
// in one line naming the flag and the fix (checked before any rank is asked for anything).
TEST(BackendOptions, SeveralMpiRanksNeedTheCpuBackendAndTheVerletList) {
  BackendOptions o;
  o.mpi_ranks = 2;
  for (const char* kind : {"cpu", "auto"}) {
    try {
      check_backend_options(kind, o);
      FAIL() << kind << ": the cell walk was taken over 2 ranks";
    } catch (const InputError& e) {
      const std::string m = e.what();
      EXPECT_TRUE(has(m, "2 MPI ranks") && has(m, "add --neighbour-list verlet") && !has(m, "\n")) << m;
    }
  }
  o.neighbour_list = NeighbourList::Verlet;
  EXPECT_NO_THROW(check_backend_options("cpu", o));
  try {
    check_backend_options("cuda", o);
    FAIL() << "the CUDA backend was taken over 2 ranks";
  } catch (const InputError& e) {
    const std::string m = e.what();
    EXPECT_TRUE(has(m, "--backend cuda") && has(m, "--backend cpu") && !has(m, "\n")) << m;
  }
  o.mpi_ranks = 1;  // one rank: the choices of one process
  o.neighbour_list = NeighbourList::Cells;
  EXPECT_NO_THROW(check_backend_options("cpu", o));
}

// --ranks-xy PXxPY: two counts of 1 or more; anything else is refused naming the flag and the
// form; a grid of another rank count than the job's is refused in one line.
TEST(BackendOptions, RankGridsParseAndMustMatchTheRankCount) {
  const RankGrid g = parse_rank_grid("2x3");
  EXPECT_EQ(g.x, 2);
  EXPECT_EQ(g.y, 3);
  EXPECT_EQ(to_string(g), "2x3");
  EXPECT_EQ(to_string(parse_rank_grid("16x1")), "16x1");
  for (const char* bad : {"", "x", "2", "2x", "x2", "0x4", "2x0", "2X2", "2x2x1", "-1x2", "2 x 2", "1234567x1"}) {
    try {
      parse_rank_grid(bad);
      FAIL() << "'" << bad << "' was taken";
    } catch (const InputError& e) {
      const std::string m = e.what();
      EXPECT_TRUE(has(m, std::string("--ranks-xy '") + bad + "'") && has(m, "PXxPY") && !has(m, "\n")) << m;
    }
  }
  BackendOptions o;
  o.neighbour_list = NeighbourList::Verlet;
  o.mpi_ranks = 6;
  o.ranks_xy = {3, 2};
  EXPECT_NO_THROW(check_backend_options("cpu", o));
  EXPECT_EQ(rank_grid_problem(o), "");
  o.ranks_xy = {2, 2};
  try {
    check_backend_options("cpu", o);
    FAIL() << "2x2 was taken for 6 ranks";
  } catch (const InputError& e) {
    EXPECT_STREQ(e.what(),
                 "--ranks-xy 2x2 makes 4 bricks, but the run has 6 MPI ranks: give px x py = 6, or launch 4 ranks "
                 "(mpirun -n 4)");
  }
  // A grid whose product is beyond an int (65536 x 65537 = 2^32 + 65536) is no grid of 65536 ranks.
  o.mpi_ranks = 65536;
  o.ranks_xy = parse_rank_grid("65536x65537");
  EXPECT_EQ(rank_grid_problem(o),
            "--ranks-xy 65536x65537 makes 4295032832 bricks, but the run has 65536 MPI ranks: give px x py = 65536, "
            "or launch 4295032832 ranks (mpirun -n 4295032832)");
}

}  // namespace
}  // namespace tillsim
