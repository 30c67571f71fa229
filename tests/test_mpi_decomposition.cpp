// A run decomposed over MPI ranks (slabs along x) writes the same snapshot bytes as the run on one
// rank, and a snapshot written by one rank count continues on another with the same bytes.
// The program runs as TILLSIM_MPIEXEC N TILLSIM_MPIEXEC_PREFLAGS tillsim run ... (the launcher and
// its rank-count flag, then its other flags).
#include <gtest/gtest.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iostream>
#include <iterator>
#include <sstream>
#include <string>
#include <vector>

#include "test_support.h"
#include "tillsim/fluid.h"
#include "tillsim/format.h"

#ifndef TILLSIM_BIN
#error "TILLSIM_BIN (path of the tillsim program) must be defined by the build"
#endif
#if !defined(TILLSIM_MPIEXEC) || !defined(TILLSIM_MPIEXEC_PREFLAGS)
#error "TILLSIM_MPIEXEC (mpiexec and its rank-count flag) and TILLSIM_MPIEXEC_PREFLAGS must be defined by the build"
#endif

namespace tillsim {
namespace {

namespace fs = std::filesystem;

constexpr double kFileDt = 0.015, kEnd = 4 * kFileDt;  // s: snapshots 0..4
constexpr int kSnapshots = 5;

// 8 x 4 x 4 grains with walls (bottom plane, y side walls, a stress-controlled top wall) and a
// periodic x of 0.168 m; the top layer is DRIVEN along x at up to 1.5 m/s, so that grains cross
// the faces of the slabs (0.084 m wide for 2 ranks, 0.056 m for 3) and the periodic boundary.
State crossing_packing() {
  test::LatticePacking o;
  o.nx = 8, o.ny = 4, o.nz = 4;
  o.periodic_y = false;
  o.layer_step = 1.0;  // touching layers, not pressed together: a valid input file
  o.jitter = 0.01;
  o.spacing = 2.1;
  State s = test::lattice_packing(17, o);
  s.params.profile.vx[1] = Real(1.5);
  s.time.t_end = kEnd;
  s.time.file_dt = kFileDt;
  s.name = "slabs";
  return s;
}

// 8 x 6 x 4 grains periodic along x and y, for 2 x 2 bricks of 0.084 m x 0.063 m (each wider
// than twice the contact range, so that no rank holds every grain of an axis as ghosts): the
// free grains start at 1.2 m/s along y and a gravity along y of 4 m/s^2 keeps them sliding under
// the driven layer, so that grains cross the brick faces along both axes, their corners and both
// periodic boundaries.
State brick_packing(int nx = 8, int ny = 6) {
  test::LatticePacking o;
  o.nx = nx, o.ny = ny, o.nz = 4;
  o.layer_step = 1.0;
  o.jitter = 0.01;
  o.spacing = 2.1;
  State s = test::lattice_packing(17, o);
  s.params.profile.vx[1] = Real(1.5);
  s.time.t_end = kEnd;
  s.time.file_dt = kFileDt;
  s.params.gravity.y = Real(4);
  for (size_t i = 0; i < s.grains.size(); ++i)
    if (!(s.grains.flags[i] & kFlagDriven)) s.grains.vy[i] += Real(1.2);
  s.name = "slabs";
  return s;
}

// The same packing saturated: a fluid grid of 7 x 3 x 5 cells (0.024 m along x: slabs of 4 and 3
// cells on 2 ranks, 2, 2 and 3 on 3), a background gradient along the periodic x, fixed-pressure
// y sides, an oscillating top pressure and a permeability that needs tens of sweeps a fluid step,
// a fluid step every 4 grain steps, to snapshot kWetLast. `chebyshev`: the accelerated solver.
constexpr int kWetLast = 2;

// fluid/tolerance = `wanted`, or twice the solver's round-off floor for s where higher (a
// single-precision build; call it again after a change that makes the solve stiffer).
void raise_tolerance_to_the_floor(State& s, double wanted) {
  s.params.fluid.tolerance = Real(std::max(wanted, 2 * double(fluid_numbers(s).round_off_floor)));
}

State saturated_packing(bool chebyshev) {
  State s = crossing_packing();
  s.time.t_end = kWetLast * kFileDt;
  FluidParams& f = s.params.fluid;
  f.enabled = 1;
  f.nx = 7, f.ny = 3, f.nz = 5;
  f.k_c = Real(3e-11);
  f.n_dem = 4;
  f.grad_x = Real(2000);
  f.side_bc_y = int32_t(FluidSideBC::kFixedPressure);
  f.p_top = Real(100), f.p_top_amp = Real(50), f.p_top_freq = Real(20);
  f.solver = int32_t(chebyshev ? FluidSolver::kChebyshev : FluidSolver::kJacobi);
  raise_tolerance_to_the_floor(s, 1e-9);
  s.name = "slabs";
  return s;
}

std::string bytes_of(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

struct Ran {
  int code;
  std::string output;  // stdout and stderr
};

// `program` on `ranks` ranks (1: without mpiexec), with the launcher's flags `launcher`.
Ran run_program(int ranks, const std::string& program, const std::string& launcher = "") {
  const std::string cmd = ranks == 1 ? program
                                     : std::string(TILLSIM_MPIEXEC) + " " + std::to_string(ranks) + " " +
                                           TILLSIM_MPIEXEC_PREFLAGS + " " + launcher + " " + program;
  const fs::path log = fs::temp_directory_path() / ("tillsim_mpi_run_" + std::to_string(::getpid()) + ".txt");
  const int st = std::system((cmd + " > " + log.string() + " 2>&1").c_str());
  Ran r{WIFEXITED(st) ? WEXITSTATUS(st) : -1, bytes_of(log)};
  fs::remove(log);
  r.output = cmd + ": exit status " + std::to_string(r.code) + "\n" + r.output;
  return r;
}

// `tillsim run ARGS` on `ranks` ranks (1: without mpiexec); `launcher` adds flags of mpiexec, and
// each rank runs the shell commands `before` first.
Ran run_with(int ranks, const std::string& args, const std::string& launcher = "", const std::string& before = "") {
  std::string program = std::string(TILLSIM_BIN) + " run " + args + " --backend cpu --threads 1 --quiet";
  if (!before.empty()) program = "sh -c '" + before + "exec " + program + "'";
  return run_program(ranks, program, launcher);
}

// The same with the Verlet list (a decomposed run needs it); the exit status (the output printed
// when it is not 0).
int run_on(int ranks, const std::string& args) {
  const Ran r = run_with(ranks, args + " --neighbour-list verlet");
  if (r.code != 0) std::cerr << r.output;
  return r.code;
}

// The lines of the program's output that it wrote itself (not the launcher's notes).
std::vector<std::string> tillsim_lines(const std::string& out) {
  std::vector<std::string> lines;
  size_t a = 0;
  while (a < out.size()) {
    const size_t b = std::min(out.find('\n', a), out.size());
    if (out.compare(a, 8, "tillsim:") == 0) lines.push_back(out.substr(a, b - a));
    a = b + 1;
  }
  return lines;
}

fs::path snapshot(const fs::path& dir, int k) {
  char b[32];
  std::snprintf(b, sizeof b, "slabs.output%05d.bin", k);
  return dir / b;
}

// Snapshots first..last of two runs, byte for byte.
void expect_same_snapshots(const fs::path& a, const fs::path& b, int first, int last) {
  for (int k = first; k <= last; ++k) {
    const std::string x = bytes_of(snapshot(a, k)), y = bytes_of(snapshot(b, k));
    ASSERT_FALSE(x.empty()) << snapshot(a, k);
    EXPECT_TRUE(x == y) << snapshot(a, k) << " and " << snapshot(b, k) << " differ";
  }
}

// The lines of `text` with each line's last tab-separated field cut off (the run log's wall-clock
// seconds per step) and every `dir` + "/" taken out (the status file's last_file).
std::string without_clock_and_dir(const std::string& text, const fs::path& dir, bool cut_last_field) {
  std::string out, line;
  std::istringstream in(text);
  const std::string prefix = dir.string() + "/";
  while (std::getline(in, line)) {
    if (cut_last_field) line = line.substr(0, line.rfind('\t'));
    for (size_t at; (at = line.find(prefix)) != std::string::npos;) line.erase(at, prefix.size());
    out += line + "\n";
  }
  return out;
}

// The run log (but its wall-clock column) and the status file (but the folder) of two runs, byte
// for byte.
void expect_same_log_and_status(const fs::path& a, const fs::path& b, const std::string& name = "slabs") {
  const std::string la = bytes_of(a / (name + ".log.tsv")), lb = bytes_of(b / (name + ".log.tsv"));
  ASSERT_GE(std::count(la.begin(), la.end(), '\n'), 2) << a;  // the header and a row at least
  EXPECT_EQ(without_clock_and_dir(la, a, true), without_clock_and_dir(lb, b, true)) << a << " and " << b;
  const std::string sa = bytes_of(a / (name + ".status")), sb = bytes_of(b / (name + ".status"));
  ASSERT_NE(sa.find("last_file "), std::string::npos) << a;
  EXPECT_EQ(without_clock_and_dir(sa, a, false), without_clock_and_dir(sb, b, false)) << a << " and " << b;
}

// A folder for the runs of a test suite, and the runs that compare with one rank.
class MpiRuns : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { dir_ = new fs::path(test::fresh_dir("mpi_decomposition")); }
  static void TearDownTestSuite() {
    fs::remove_all(*dir_);
    delete dir_;
  }
  static std::string out(const std::string& name) { return (*dir_ / name).string(); }
  static std::string wet(const std::string& name, bool chebyshev) {
    return name + (chebyshev ? "_chebyshev" : "_jacobi");
  }
  // s written as NAME.bin and run on one rank and on `ranks` (with more `flags`): every snapshot
  // (0 to t_end) byte for byte, and the run log (but its wall-clock column) and the status file.
  static void expect_the_bytes_of_one_rank(const State& s, const std::string& name, int ranks,
                                           const std::string& flags = "") {
    const std::string many = name + std::to_string(ranks);
    write_state(s, out(name + ".bin"));
    ASSERT_EQ(run_on(1, out(name + ".bin") + " --output-dir " + out(name + "1")), 0);
    ASSERT_EQ(run_on(ranks, out(name + ".bin") + " --output-dir " + out(many) + " " + flags), 0);
    expect_same_snapshots(out(name + "1"), out(many), 0, int(std::lround(s.time.t_end / s.time.file_dt)));
    expect_same_log_and_status(out(name + "1"), out(many), s.name);
  }
  // `input` run on `ranks` (with `flags`) to snapshot `mid`, which is continued on 3 ranks and on
  // 1 to t_end: snapshots mid + 1 .. last byte for byte those of the uninterrupted `reference`.
  static void expect_restarts_on_other_rank_counts(const std::string& input, int ranks, const std::string& flags,
                                                   int mid, double t_end, int last, const std::string& reference,
                                                   const std::string& name) {
    const std::string half = out(name + "_half" + std::to_string(ranks));
    ASSERT_EQ(
        run_on(ranks, input + " " + flags + " --output-dir " + half + " --t-end " + std::to_string(mid * kFileDt)), 0);
    const std::string at_mid = snapshot(half, mid).string();
    for (int again : {3, 1}) {
      const std::string d = out(name + "_cont" + std::to_string(again));
      ASSERT_EQ(run_on(again, at_mid + " --output-dir " + d + " --t-end " + std::to_string(t_end)), 0) << again;
      expect_same_snapshots(reference, d, mid + 1, last);
    }
  }
  static fs::path* dir_;
};
fs::path* MpiRuns::dir_ = nullptr;

// The slabs: the dry packing and both saturated ones run on one rank first.
class MpiDecomposition : public MpiRuns {
 protected:
  static void SetUpTestSuite() {
    MpiRuns::SetUpTestSuite();
    write_state(crossing_packing(), (*dir_ / "slabs.bin").string());
    ASSERT_EQ(run_on(1, in() + " --output-dir " + out("one")), 0);
    for (bool chebyshev : {false, true}) {
      write_state(saturated_packing(chebyshev), wet_in(chebyshev));
      ASSERT_EQ(run_on(1, wet_in(chebyshev) + " --output-dir " + out(wet("one", chebyshev))), 0);
    }
  }
  static std::string wet_in(bool chebyshev) { return out(wet("wet", chebyshev) + ".bin"); }
  static std::string in() { return (*dir_ / "slabs.bin").string(); }
};

// The bricks: the dry brick packing run on one rank first.
class MpiDecompositionBricks : public MpiRuns {
 protected:
  static void SetUpTestSuite() {
    MpiRuns::SetUpTestSuite();
    write_state(brick_packing(), bricks_in());
    ASSERT_EQ(run_on(1, bricks_in() + " --output-dir " + out("bricks_one")), 0);
  }
  static std::string bricks_in() { return (*dir_ / "bricks.bin").string(); }
};

// The bricks without a run first (each test runs its own on one rank, or none).
class MpiDecompositionBrickRuns : public MpiRuns {};

TEST_F(MpiDecomposition, TheScenarioCrossesSlabFacesAndThePeriodicBoundary) {
  const State a = read_state(snapshot(out("one"), 0).string());
  const State b = read_state(snapshot(out("one"), kSnapshots - 1).string());
  const Real L = a.params.domain.length.x;
  size_t wrapped = 0, crossed = 0;
  for (size_t i = 0; i < a.grains.size(); ++i) {
    wrapped += b.grains.x[i] < a.grains.x[i] - Real(0.5) * L;  // moved +x past the boundary
    crossed += int(a.grains.x[i] / (L / 3)) != int(b.grains.x[i] / (L / 3));
  }
  EXPECT_GT(wrapped, 3u);
  EXPECT_GT(crossed, 10u);
  EXPECT_GT(b.history.partner.size(), b.grains.size());  // contacts with history throughout
}

TEST_F(MpiDecomposition, TwoAndThreeRanksGiveTheBytesOfOne) {
  for (int ranks : {2, 3}) {
    const std::string d = out("ranks" + std::to_string(ranks));
    ASSERT_EQ(run_on(ranks, in() + " --output-dir " + d), 0) << ranks << " ranks";
    expect_same_snapshots(out("one"), d, 0, kSnapshots - 1);
    expect_same_log_and_status(out("one"), d);
  }
}

// The run's header names the grid of bricks chosen for the state (without --ranks-xy too).
TEST_F(MpiDecomposition, TheRunHeaderNamesTheRankGridItChose) {
  const Ran r = run_program(2, std::string(TILLSIM_BIN) + " run " + in() +
                                   " --backend cpu --threads 1 --neighbour-list verlet --output-dir " + out("header"));
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("backend cpu (2 MPI ranks (bricks of 2x1) of 1 OpenMP thread, Verlet list"),
            std::string::npos)
      << r.output;
}

TEST_F(MpiDecomposition, ARestartOnAnotherRankCountGivesTheSameBytes) {
  expect_restarts_on_other_rank_counts(in(), 2, "", kSnapshots / 2, kEnd, kSnapshots - 1, out("one"), "dry");
}

// The saturated packing's grains cross the slab faces and the periodic boundary, the pressure
// field varies along x, the solves take more than one check of sweeps, and the fluid pushes the
// grains: the decomposed fluid step has something to get wrong.
TEST_F(MpiDecomposition, TheSaturatedScenarioExercisesTheFluidAcrossTheSlabs) {
  for (bool chebyshev : {false, true}) {
    const State a = read_state(snapshot(out(wet("one", chebyshev)), 0).string());
    const State b = read_state(snapshot(out(wet("one", chebyshev)), kWetLast).string());
    const Real L = a.params.domain.length.x;
    size_t wrapped = 0, crossed = 0;
    for (size_t i = 0; i < a.grains.size(); ++i) {
      wrapped += b.grains.x[i] < a.grains.x[i] - Real(0.5) * L;
      crossed += int(a.grains.x[i] / (L / 3)) != int(b.grains.x[i] / (L / 3));
    }
    EXPECT_GT(wrapped, 1u);
    EXPECT_GT(crossed, 10u);
    const FluidState& f = b.fluid;
    ASSERT_EQ(f.p.size(), size_t(7 * 3 * 5));
    const auto [lo, hi] = std::minmax_element(f.p.begin(), f.p.begin() + 7);  // the bottom row along x
    EXPECT_GT(*hi - *lo, Real(1)) << "Pa";
    ASSERT_EQ(f.grain_fx.size(), b.grains.size());
    EXPECT_NE(f.grain_fx[0], Real(0));
    EXPECT_NE(f.phi[0], f.phi[3]);
  }
  // The Jacobi solves need more than one check (4 sweeps): the stop test decides. Column 11 of
  // the run log is the last solve's sweep count.
  std::ifstream log(fs::path(out(wet("one", false))) / "slabs.log.tsv");
  int most = 0, rows = 0;
  for (std::string line; std::getline(log, line);) {
    if (line.empty() || !std::isdigit(static_cast<unsigned char>(line[0]))) continue;
    size_t at = 0;
    for (int column = 1; column < 11; ++column) at = line.find('\t', at) + 1;
    most = std::max(most, std::stoi(line.substr(at)));
    ++rows;
  }
  EXPECT_GT(rows, 0);
  EXPECT_GT(most, 8);
}

// A saturated run on 2 and 3 ranks writes the bytes of one rank in every snapshot: the porosity,
// the solve, its stop test and the fluid forces of the decomposed fluid step are those of one
// rank (Jacobi here; Chebyshev in the restart below, on 2 and 3 ranks).
TEST_F(MpiDecomposition, ASaturatedRunOnTwoAndThreeRanksGivesTheBytesOfOne) {
  for (int ranks : {2, 3}) {
    const std::string d = out(wet("ranks" + std::to_string(ranks), false));
    ASSERT_EQ(run_on(ranks, wet_in(false) + " --output-dir " + d), 0) << ranks << " ranks";
    expect_same_snapshots(out(wet("one", false)), d, 0, kWetLast);
    expect_same_log_and_status(out(wet("one", false)), d);
  }
}

// A saturated snapshot of 2 ranks continued on 3 and on 1 gives the bytes of the uninterrupted run
// (Chebyshev: the bound of its weights reduced over the ranks too).
TEST_F(MpiDecomposition, ASaturatedRestartOnAnotherRankCountGivesTheSameBytes) {
  expect_restarts_on_other_rank_counts(wet_in(true), 2, "", 1, kWetLast * kFileDt, kWetLast, out(wet("one", true)),
                                       "wet");
}

// Cells wider than twice the contact range (3 cells of 0.056 m along x; the range is 0.0224 m):
// a cell's trilinear weights reach half a cell beyond its slab, farther than the contact
// ghosts, so the porosity is right on 2 ranks only because the ghosts reach half a cell.
TEST_F(MpiDecomposition, ASaturatedRunOnCellsWiderThanTheContactRangeGivesTheBytesOfOne) {
  State s = saturated_packing(false);
  s.params.fluid.nx = 3;
  expect_the_bytes_of_one_rank(s, "coarse", 2);
}

// A bounded x (side walls, fixed-pressure x sides): the end slabs own the end columns and no
// ghost column wraps; 3 ranks give one rank's bytes.
TEST_F(MpiDecomposition, ASaturatedRunInABoundedXGivesTheBytesOfOne) {
  State s = saturated_packing(false);
  s.params.domain.periodic_x = 0;
  s.params.profile.vx[1] = 0;  // (a driven layer would leave through the side wall)
  s.params.fluid.side_bc_x = int32_t(FluidSideBC::kFixedPressure);
  expect_the_bytes_of_one_rank(s, "bounded", 3);
}

// A solve that does not converge stops the run on every rank together, as on one rank: the same
// line, exit status 3.
TEST_F(MpiDecomposition, AnUnconvergedSolveStopsEveryRankInOneLine) {
  State s = saturated_packing(false);
  s.params.fluid.max_iter = 4;
  s.params.fluid.max_unconverged = 3;
  write_state(s, out("stiff.bin"));
  std::vector<std::string> lines[2];
  for (int ranks : {1, 2}) {
    const Ran r = run_with(
        ranks, out("stiff.bin") + " --neighbour-list verlet --output-dir " + out("stiff" + std::to_string(ranks)));
    EXPECT_EQ(r.code, 3) << r.output;
    lines[ranks - 1] = tillsim_lines(r.output);
  }
  // The stiffness warning of the input, then the stop.
  ASSERT_EQ(lines[0].size(), 2u) << ::testing::PrintToString(lines[0]);
  EXPECT_NE(lines[0][1].find("did not converge for 3 consecutive fluid steps"), std::string::npos) << lines[0][1];
  EXPECT_EQ(lines[1], lines[0]);
}

// Below the solver's round-off floor the stop names fluid/tolerance and the floor (of the whole
// state's porosity) on every rank count alike.
TEST_F(MpiDecomposition, AnUnconvergedSolveBelowTheRoundOffFloorNamesItOnEveryRank) {
  State s = saturated_packing(false);
  s.params.fluid.max_iter = 4;
  s.params.fluid.max_unconverged = 1;
  s.params.fluid.solver = int32_t(FluidSolver::kJacobi);  // (never refused before the run)
  s.params.fluid.tolerance = fluid_numbers(s).round_off_floor / 10;
  write_state(s, out("floor.bin"));
  std::vector<std::string> lines[2];
  for (int ranks : {1, 2}) {
    const Ran r = run_with(
        ranks, out("floor.bin") + " --neighbour-list verlet --output-dir " + out("floor" + std::to_string(ranks)));
    EXPECT_EQ(r.code, 3) << r.output;
    lines[ranks - 1] = tillsim_lines(r.output);
  }
  ASSERT_FALSE(lines[0].empty());
  EXPECT_NE(lines[0].back().find("fluid/tolerance is below the round-off floor of Jacobi sweeps"), std::string::npos)
      << lines[0].back();
  EXPECT_EQ(lines[1], lines[0]);
}

// Two grains closing across a face of two slabs (x = 0.1, and the periodic x = 0.2 = 0) from a gap
// within the skin: at the build the one
// beyond the face is farther than 2 r_max from the other's slab, but within the range 2 r_max +
// skin, so it must be a ghost there for the two to meet before the next build (each moves less
// than half the skin before they touch).
TEST_F(MpiDecomposition, APairClosingAcrossAFaceFromWithinTheSkinMeets) {
  State s = test::empty_state({0, 0, 0}, {Real(0.2), Real(0.1), Real(0.1)}, true);
  const Real r = Real(0.01), half_skin = Real(0.1) * r;                   // --skin 0.1 of the diameter 2 r
  const Real xa = Real(0.0995), xb = xa + 2 * r + Real(1.6) * half_skin;  // the face of 2 ranks: x = 0.1
  test::add_grain(s, {xa, Real(0.05), Real(0.05)}, r, {Real(0.5), 0, 0});
  test::add_grain(s, {xb, Real(0.05), Real(0.05)}, r, {Real(-0.5), 0, 0});
  // The same across the periodic boundary x = 0.2 = 0, the other face of the two slabs.
  test::add_grain(s, {xa + Real(0.1), Real(0.02), Real(0.05)}, r, {Real(0.5), 0, 0});
  test::add_grain(s, {xb - Real(0.1), Real(0.02), Real(0.05)}, r, {Real(-0.5), 0, 0});
  s.time.t_end = 0.004;
  s.time.file_dt = 0.004;
  s.name = "slabs";
  write_state(s, out("pair.bin"));
  ASSERT_EQ(run_on(1, out("pair.bin") + " --output-dir " + out("pair1")), 0);
  ASSERT_EQ(run_on(2, out("pair.bin") + " --output-dir " + out("pair2")), 0);
  const State one = read_state(snapshot(out("pair1"), 1).string());
  EXPECT_LT(one.grains.vx[0], Real(0));  // they met and bounced
  EXPECT_LT(one.grains.vx[2], Real(0));
  expect_same_snapshots(out("pair1"), out("pair2"), 1, 1);
}

// Slabs thinner than the contact range are refused in one line with exit status 2, before anything
// is written (the other refusals: test_backend_options, test_slab_layout; the domain's y, 0.084 m
// between walls, takes 1 x 2 bricks, the choice without --ranks-xy).
TEST_F(MpiDecomposition, SlabsThinnerThanTheRangeAreRefusedInOneLine) {
  State thin = crossing_packing();
  thin.params.domain.length.x = Real(0.042);  // two slabs of 0.021 m; the range is 0.0224 m
  thin.params.domain.periodic_x = 0;          // (side walls: a periodic axis needs 3 cells)
  thin.grains.resize(0);
  thin.history.clear_for(0);
  test::add_grain(thin, {Real(0.021), Real(0.04), Real(0.02)}, Real(0.0102));
  const std::string thin_in = out("thin.bin");
  write_state(thin, thin_in);
  const Ran sliced = run_with(2, thin_in + " --neighbour-list verlet --ranks-xy 2x1 --output-dir " + out("thin"));
  EXPECT_EQ(sliced.code, 2) << sliced.output;
  const std::vector<std::string> a = tillsim_lines(sliced.output);
  ASSERT_EQ(a.size(), 1u) << sliced.output;
  EXPECT_NE(a[0].find("--ranks-xy 2x1 would cut domain/length x = 0.042 m into slabs 0.021 m wide, thinner than "
                      "the contact range"),
            std::string::npos)
      << a[0];
  EXPECT_NE(a[0].find("at most 1 rank fits along x; leave --ranks-xy out for 1x2, which fits"), std::string::npos)
      << a[0];

  EXPECT_FALSE(fs::exists(out("thin") + "/slabs.output00000.bin"));
}

// A snapshot that cannot be written (past a file-size limit, as on a full disk: the limit holds
// for the whole job, and the program ignores SIGXFSZ) ends the run on two ranks as on one: one
// line naming the file, exit status 3, no temporary file left, and no rank left waiting.
TEST_F(MpiDecomposition, ASnapshotPastAFullDiskEndsTheRunInOneLineOnEveryRankCount) {
  const std::string snapshot_zero = "slabs.output00000.bin";
  for (int ranks : {1, 2}) {
    const std::string d = out("full" + std::to_string(ranks));
    fs::create_directories(d);
    // 16 KiB: the lock, status and log files fit, the snapshot of 128 grains (about 40 KiB) does
    // not. The ranks only have the limit (the launcher's shared memory would not fit it), and talk
    // over TCP (so would theirs).
    const Ran r =
        run_with(ranks, in() + " --neighbour-list verlet --output-dir " + d, "--mca btl self,tcp", "ulimit -f 32; ");
    EXPECT_EQ(r.code, 3) << r.output;
    const std::vector<std::string> lines = tillsim_lines(r.output);
    ASSERT_EQ(lines.size(), 1u) << r.output;
    EXPECT_NE(lines[0].find(snapshot_zero + ": cannot write"), std::string::npos) << lines[0];
    EXPECT_NE(lines[0].find(std::strerror(EFBIG)), std::string::npos) << ranks << " ranks: " << lines[0];
    EXPECT_FALSE(fs::exists(fs::path(d) / (snapshot_zero + ".tmp"))) << ranks << " ranks";
    EXPECT_FALSE(fs::exists(fs::path(d) / snapshot_zero)) << ranks << " ranks";
    EXPECT_NE(bytes_of(fs::path(d) / "slabs.status").find("failed: "), std::string::npos) << ranks << " ranks";
  }
}

// A run the watchdog stops (a grain launched upwards at 300 m/s, owned by the last rank) ends on
// 2 ranks as on one: the same one-line message, exit status 3, the same crash file (the
// state at the failure, gathered once) and status file.
TEST_F(MpiDecomposition, AWatchdogStopIsOneRanksMessageAndCrashFile) {
  State s = crossing_packing();
  size_t far = 0;
  for (size_t i = 0; i < s.grains.size(); ++i)
    if (s.grains.x[i] > s.grains.x[far]) far = i;
  s.grains.vz[far] = Real(300);
  write_state(s, out("launched.bin"));
  std::string message, crash;
  for (int ranks : {1, 2}) {
    const std::string d = out("launched" + std::to_string(ranks));
    const Ran r = run_with(ranks, out("launched.bin") + " --neighbour-list verlet --output-dir " + d);
    EXPECT_EQ(r.code, 3) << r.output;
    const std::vector<std::string> lines = tillsim_lines(r.output);
    ASSERT_EQ(lines.size(), 1u) << r.output;
    std::string line = lines[0];
    for (size_t at; (at = line.find(d)) != std::string::npos;) line.erase(at, d.size());  // (the folder)
    const std::string bytes = bytes_of(fs::path(d) / "slabs.crash.bin");
    ASSERT_FALSE(bytes.empty()) << d;
    if (ranks == 1) {
      EXPECT_NE(line.find("watchdog: grain " + std::to_string(far)), std::string::npos) << line;
      message = line, crash = bytes;
      continue;
    }
    EXPECT_EQ(line, message) << ranks << " ranks";
    EXPECT_TRUE(bytes == crash) << ranks << " ranks: the crash files differ";
    expect_same_log_and_status(out("launched1"), d);
  }
}


// Four ranks as 2 x 2 bricks (--ranks-xy; the grid chosen for this domain is 4 x 1, the least
// ghost surface: 4 faces of 0.126 m against 2 of 0.126 m and 2 of 0.168 m) write the bytes of one
// rank in every snapshot. The scenario's grains cross the brick faces along x and along y, their
// corners (both at once) and both periodic boundaries, with contacts throughout.
TEST_F(MpiDecompositionBricks, FourRanksAsTwoByTwoBricksGiveTheBytesOfOne) {
  const State a = read_state(snapshot(out("bricks_one"), 0).string());
  const State b = read_state(snapshot(out("bricks_one"), kSnapshots - 1).string());
  const Real Lx = a.params.domain.length.x, Ly = a.params.domain.length.y;
  size_t wrapped_x = 0, wrapped_y = 0, crossed_x = 0, crossed_y = 0, corners = 0;
  for (size_t i = 0; i < a.grains.size(); ++i) {
    wrapped_x += b.grains.x[i] < a.grains.x[i] - Real(0.5) * Lx;
    wrapped_y += b.grains.y[i] < a.grains.y[i] - Real(0.5) * Ly;
    const bool bx = int(a.grains.x[i] / (Lx / 2)) != int(b.grains.x[i] / (Lx / 2));
    const bool by = int(a.grains.y[i] / (Ly / 2)) != int(b.grains.y[i] / (Ly / 2));
    crossed_x += bx, crossed_y += by, corners += bx && by;
  }
  EXPECT_GT(wrapped_x, 3u);
  EXPECT_GT(wrapped_y, 10u);
  EXPECT_GT(crossed_x, 10u);
  EXPECT_GT(crossed_y, 10u);
  EXPECT_GT(corners, 5u);
  EXPECT_GT(b.history.partner.size(), b.grains.size() / 4);  // (the sliding bed keeps fewer contacts)

  const std::string d = out("bricks4");
  ASSERT_EQ(run_on(4, bricks_in() + " --ranks-xy 2x2 --output-dir " + d), 0);
  expect_same_snapshots(out("bricks_one"), d, 0, kSnapshots - 1);
}

// A snapshot of 2 x 2 bricks continued on 3 ranks (3 x 1) and on 1 gives the bytes of the
// uninterrupted run.
TEST_F(MpiDecompositionBricks, ARestartOfTwoByTwoBricksOnThreeRanksAndOnOneGivesTheSameBytes) {
  expect_restarts_on_other_rank_counts(bricks_in(), 4, "--ranks-xy 2x2", kSnapshots / 2, kEnd, kSnapshots - 1,
                                       out("bricks_one"), "bricks");
}

// A saturated run on 2 x 2 bricks of whole cells (7 x 3 cells: columns 0-2 and 3-6 along x, rows
// 0 and 1-2 along y, y walls with fixed-pressure sides; Chebyshev, for 0.0075 s) gives one
// rank's bytes: the ghost columns along both axes, the corner columns of the gradients and the
// porosity's ghosts along y.
TEST_F(MpiDecompositionBrickRuns, ASaturatedRunOnTwoByTwoBricksGivesTheBytesOfOne) {
  State s = saturated_packing(true);
  s.time.t_end = s.time.file_dt = 0.5 * kFileDt;
  expect_the_bytes_of_one_rank(s, "wet_walls", 4, "--ranks-xy 2x2");
}

// The brick packing saturated, periodic along y too (background gradients along x and along y, no
// y sides): Chebyshev on 2 x 2 bricks, whose ghost columns wrap across both periodic boundaries,
// gives one rank's bytes (for 0.0075 s).
TEST_F(MpiDecompositionBrickRuns, ASaturatedRunOnTwoByTwoBricksPeriodicInXAndYGivesTheBytesOfOne) {
  State s = brick_packing();
  s.params.fluid = saturated_packing(true).params.fluid;
  s.params.fluid.side_bc_y = int32_t(FluidSideBC::kNoFlow);
  s.params.fluid.grad_y = Real(1500);
  s.time.t_end = s.time.file_dt = 0.5 * kFileDt;
  expect_the_bytes_of_one_rank(s, "wet_bricks", 4, "--ranks-xy 2x2");
}

// Cells wider than twice the contact range along y (4 x 8 x 4 grains, 3 cells of 0.056 m along y;
// the range is 0.0224 m) on 1 x 2 bricks (--ranks-xy): a cell's trilinear weights reach half a
// cell beyond its brick along y, so the porosity is right only because the ghosts reach half a
// cell along y too.
TEST_F(MpiDecompositionBrickRuns, ASaturatedRunOnCellsWiderThanTheContactRangeAlongYGivesTheBytesOfOne) {
  State s = brick_packing(4, 8);
  s.params.fluid = saturated_packing(true).params.fluid;
  s.params.fluid.side_bc_y = int32_t(FluidSideBC::kNoFlow);
  s.params.fluid.nx = 4, s.params.fluid.ny = 3;
  s.time.t_end = kFileDt;
  expect_the_bytes_of_one_rank(s, "coarse_y", 2, "--ranks-xy 1x2");
}

// A grid of another rank count than the job's is refused in one line, exit status 2, before
// anything is written (here 2 x 2 for the one rank of a run without mpirun; a grid too thin for
// the domain: SlabsThinnerThanTheRangeAreRefusedInOneLine, test_slab_layout).
TEST_F(MpiDecompositionBrickRuns, ARankGridOfAnotherRankCountIsRefusedInOneLine) {
  write_state(brick_packing(), out("bricks.bin"));
  const Ran odd = run_with(1, out("bricks.bin") + " --neighbour-list verlet --ranks-xy 2x2 --output-dir " + out("odd"));
  EXPECT_EQ(odd.code, 2) << odd.output;
  const std::vector<std::string> b = tillsim_lines(odd.output);
  ASSERT_EQ(b.size(), 1u) << odd.output;
  EXPECT_NE(b[0].find("--ranks-xy 2x2 makes 4 bricks, but the run has 1 MPI rank: give px x py = 1, or launch 4 "
                      "ranks (mpirun -n 4)"),
            std::string::npos)
      << b[0];
  EXPECT_FALSE(fs::exists(out("odd") + "/slabs.output00000.bin"));
}

}  // namespace
}  // namespace tillsim
