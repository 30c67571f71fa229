// The error contract of the tillsim program for inputs that are not a well-formed file or options
// that are out of range: ONE line naming the file (or the option), exit status 2 for bad input, 3
// for a run that cannot go on (memory), never a hang, a crash or "internal error". Each case runs
// the program itself, under `timeout` where the old behaviour was a hang.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>
#include <type_traits>
#include <vector>

#include "format_image.h"
#include "test_support.h"
#include "tillsim/format.h"

#ifndef TILLSIM_BIN
#error "TILLSIM_BIN (path of the tillsim program) must be defined by the build"
#endif

namespace tillsim {
namespace {

namespace fs = std::filesystem;

const fs::path& work_dir() {
  static const fs::path d = test::fresh_dir("contract");
  return d;
}

struct Outcome {
  int code = -1;
  std::string err;
  double wall_s = 0;
};

// `prefix` runs before the program in the same shell (ulimit ...); the program is killed after
// `timeout_s` (exit 124 then).
Outcome run_program(const std::string& args, const std::string& tag, int timeout_s = 20,
                    const std::string& prefix = "") {
  const fs::path err = work_dir() / (tag + ".stderr");
  const std::string cmd = "sh -c '" + prefix + " exec timeout -k 2 " + std::to_string(timeout_s) + " \"" + TILLSIM_BIN +
                          "\" " + args + "' </dev/null >/dev/null 2>'" + err.string() + "'";
  const auto t0 = std::chrono::steady_clock::now();
  const int st = std::system(cmd.c_str());
  Outcome o;
  o.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  o.code = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  std::ifstream f(err);
  std::stringstream b;
  b << f.rdbuf();
  o.err = b.str();
  return o;
}

// One line (a trailing newline allowed) that contains every piece.
void expect_one_line(const Outcome& o, std::initializer_list<std::string> pieces) {
  const std::string t = o.err.size() && o.err.back() == '\n' ? o.err.substr(0, o.err.size() - 1) : o.err;
  EXPECT_EQ(t.find('\n'), std::string::npos) << "more than one line: " << o.err;
  EXPECT_EQ(t.find("internal error"), std::string::npos) << t;
  for (const std::string& p : pieces) EXPECT_NE(t.find(p), std::string::npos) << "'" << p << "' missing in: " << t;
}

// A small valid input: 8 grains on a loose lattice in a closed box with gravity, explicit dt.
State small_state() {
  State s = test::empty_state({0, 0, 0}, test::v3(0.1, 0.1, 0.1), false);
  s.name = "ic";
  s.params.material.E = Real(1e7);
  s.params.material.mu = Real(0.5);
  s.params.gravity = test::v3(0, 0, -9.81);
  s.params.bottom_wall = 1;
  for (int k = 0; k < 2; ++k)
    for (int j = 0; j < 2; ++j)
      for (int i = 0; i < 2; ++i)
        test::add_grain(s, test::v3(0.025 + 0.05 * i, 0.025 + 0.05 * j, 0.011 + 0.03 * k), Real(0.01));
  s.params.dt = Real(0.05) * test::time_scale(s);
  s.time.t_end = Real(20) * s.params.dt;
  s.time.file_dt = Real(10) * s.params.dt;
  return s;
}

std::string write_input(const State& s, const std::string& tag) {
  const fs::path p = work_dir() / (tag + ".bin");
  write_state(s, p.string());
  return p.string();
}

std::string q(const std::string& path) { return "\"" + path + "\""; }

std::string run_args(const std::string& file, const std::string& tag, const std::string& extra = "") {
  return "run " + q(file) + " --backend cpu --quiet --output-dir " + q((work_dir() / ("out_" + tag)).string()) + " " +
         extra;
}

// ---------------------------------------------------------------------------------------------
// Input files that are not regular files, or not there.

TEST(InputContract, FifoInputIsRefusedNotWaitedOn) {
  const fs::path fifo = work_dir() / "input.fifo";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  for (const char* cmd : {"info", "run", "vtk"}) {
    SCOPED_TRACE(cmd);
    const std::string args =
        std::string(cmd) + " " + q(fifo.string()) +
        (std::string(cmd) == "run" ? " --output-dir " + q((work_dir() / "out_fifo").string()) : "");
    const Outcome o = run_program(args, std::string("fifo_") + cmd, 10);
    EXPECT_EQ(o.code, 2) << o.err;
    expect_one_line(o, {fifo.string(), "not a regular file"});
  }
}

TEST(InputContract, DirectoryAndMissingInputAreInputErrors) {
  const fs::path dir = work_dir() / "a_directory.bin";
  fs::create_directories(dir);
  const fs::path missing = work_dir() / "missing.bin";
  for (const char* cmd : {"info", "run", "vtk"})
    for (const fs::path& p : {dir, missing}) {
      SCOPED_TRACE(std::string(cmd) + " " + p.string());
      const Outcome o = run_program(std::string(cmd) + " " + q(p.string()), std::string("nofile_") + cmd);
      EXPECT_EQ(o.code, 2) << o.err;
      expect_one_line(o, {p.string(), p == dir ? "not a regular file" : "cannot open"});
    }
}

TEST(InputContract, OutputDirectoryThatIsAFileIsAnInputError) {
  const std::string in = write_input(small_state(), "outfile");
  const fs::path file = work_dir() / "not_a_dir";
  std::ofstream(file) << "x";
  const Outcome o = run_program("run " + q(in) + " --backend cpu --quiet --output-dir " + q(file.string()), "outfile");
  EXPECT_EQ(o.code, 2) << o.err;
  expect_one_line(o, {"--output-dir", file.string(), "not a directory"});
}

// ---------------------------------------------------------------------------------------------
// Numeric options: finite and in range, one line naming the option, exit 2.

TEST(InputContract, BadNumericOptionsAreRefused) {
  const std::string in = write_input(small_state(), "opts");
  struct Case {
    std::string args, option;
  };
  const Case cases[] = {
      {run_args(in, "o1", "--t-end -1"), "--t-end"},
      {run_args(in, "o2", "--t-end nan"), "--t-end"},
      {run_args(in, "o3", "--t-end inf"), "--t-end"},
      {run_args(in, "o4", "--max-wall nan"), "--max-wall"},
      {run_args(in, "o5", "--max-wall -3"), "--max-wall"},
      {run_args(in, "o6", "--memory-limit -5"), "--memory-limit"},
      {run_args(in, "o7", "--device -2"), "--device"},
      {"vtk " + q(in) + " --jobs -1", "--jobs"},
      {"bench --backend cpu --grains 0", "--grains"},
      {"bench --backend cpu --steps -1", "--steps"},
      {"bench --backend cpu --warmup -1", "--warmup"},
      {"bench --backend cpu --fluid-cell nan", "--fluid-cell"},
      {"bench --backend cpu --fluid-cell 0", "--fluid-cell"},
      {"bench --backend cpu --fluid-every 0", "--fluid-every"},
  };
  int k = 0;
  for (const Case& c : cases) {
    SCOPED_TRACE(c.args);
    const Outcome o = run_program(c.args, "opt" + std::to_string(k++));
    EXPECT_EQ(o.code, 2) << o.err;
    expect_one_line(o, {c.option});
  }
}

// The contact-search flags: a bad name or skin, and a skin whose wider cells do not fit a periodic
// domain: one line naming the flag, exit 2.
TEST(InputContract, BadNeighbourListFlagsAreRefused) {
  const std::string in = write_input(small_state(), "nlist");
  State narrow = test::empty_state({0, 0, 0}, test::v3(0.07, 0.07, 0.1), true);  // 3 cells of 2 r, 1 of 4 r
  narrow.name = "narrow";
  test::add_grain(narrow, test::v3(0.035, 0.035, 0.05), Real(0.01));
  narrow.params.dt = Real(0.05) * test::time_scale(narrow);
  narrow.time.t_end = Real(20) * narrow.params.dt;
  narrow.time.file_dt = Real(10) * narrow.params.dt;
  const std::string narrow_in = write_input(narrow, "narrow");
  struct Case {
    std::string args;
    std::vector<std::string> pieces;
  };
  const Case cases[] = {
      {run_args(in, "nl1", "--neighbour-list verlett"), {"--neighbour-list", "cells, verlet"}},
      {run_args(in, "nl2", "--neighbour-list verlet --skin 0"), {"--skin", "(0, 1]"}},
      {run_args(in, "nl3", "--neighbour-list verlet --skin nan"), {"--skin", "(0, 1]"}},
      {run_args(in, "nl4", "--neighbour-list verlet --skin 1.5"), {"--skin", "(0, 1]"}},
      {run_args(in, "nl5", "--neighbour-list verlet --skin 0.1x"), {"--skin", "(0, 1]"}},
      {"bench --backend cpu --grains 64 --steps 1 --skin -1", {"--skin", "(0, 1]"}},
      {run_args(narrow_in, "nl6", "--neighbour-list verlet --skin 1"), {"shorter than 3 contact cells", "--skin"}},
  };
  int k = 0;
  for (const Case& c : cases) {
    SCOPED_TRACE(c.args);
    const Outcome o = run_program(c.args, "nl" + std::to_string(k++));
    EXPECT_EQ(o.code, 2) << o.err;
    expect_one_line(o, {});
    for (const std::string& p : c.pieces)
      EXPECT_NE(o.err.find(p), std::string::npos) << "'" << p << "' missing in: " << o.err;
  }
  // The same inputs run with a usable skin.
  EXPECT_EQ(run_program(run_args(in, "nl_ok", "--neighbour-list verlet --skin 0.2"), "nl_ok").code, 0);
  EXPECT_EQ(run_program(run_args(narrow_in, "nl_ok2", "--neighbour-list verlet --skin 0.1"), "nl_ok2").code, 0);
}

// An option that means something only beside another (the skin with the Verlet list, the CUDA
// backend's choices, the CPU backend's threads, the bench's fluid settings with --fluid) is refused
// when given without it, in one line naming both options and the fix, exit 2: never silently
// ignored. With --backend auto the backend is not known yet, so both backends' flags are accepted.
TEST(InputContract, OptionsWithoutTheOptionTheyBelongToAreRefused) {
  const std::string in = write_input(small_state(), "orphan");
  struct Case {
    std::string args;
    std::vector<std::string> pieces;
  };
  const std::string bench = "bench --grains 64 --steps 1 --warmup 0 ";
  const Case cases[] = {
      {run_args(in, "or1", "--skin 0.2"), {"--skin", "--neighbour-list verlet"}},
      {run_args(in, "or2", "--neighbour-list cells --skin 0.1"), {"--skin", "--neighbour-list verlet"}},
      {bench + "--backend cpu --skin 0.2", {"--skin", "--neighbour-list verlet"}},
      {run_args(in, "or3", "--gather warp"), {"--gather", "--backend cpu", "--backend cuda"}},
      {run_args(in, "or4", "--fluid-solve block"), {"--fluid-solve", "--backend cpu", "--backend cuda"}},
      {run_args(in, "or5", "--no-graphs"), {"--no-graphs", "--backend cpu", "--backend cuda"}},
      {run_args(in, "or6", "--watchdog-scan host"), {"--watchdog-scan", "--backend cpu", "--backend cuda"}},
      {run_args(in, "or7", "--device 1"), {"--device", "--backend cpu", "--backend cuda"}},
      {bench + "--backend cpu --gather lanes8", {"--gather", "--backend cpu", "--backend cuda"}},
      {"run " + q(in) + " --backend cuda --threads 2 --quiet", {"--threads", "--backend cuda", "--backend cpu"}},
      {bench + "--backend cpu --fluid-cell 3", {"--fluid-cell", "--fluid"}},
      {bench + "--backend cpu --fluid-every 2", {"--fluid-every", "--fluid"}},
      {bench + "--backend cpu --fluid-solver jacobi", {"--fluid-solver", "--fluid"}},
  };
  int k = 0;
  for (const Case& c : cases) {
    SCOPED_TRACE(c.args);
    const Outcome o = run_program(c.args, "orphan" + std::to_string(k++));
    EXPECT_EQ(o.code, 2) << o.err;
    expect_one_line(o, {});
    for (const std::string& p : c.pieces)
      EXPECT_NE(o.err.find(p), std::string::npos) << "'" << p << "' missing in: " << o.err;
  }
  // Beside the option they belong to (or under --backend auto) they run.
  EXPECT_EQ(run_program(run_args(in, "or_ok1", "--neighbour-list verlet --skin 0.2"), "orphan_ok1").code, 0);
  const std::string auto_run = "run " + q(in) + " --backend auto --quiet --threads 1 --gather warp --output-dir " +
                               q((work_dir() / "out_or_ok2").string());
  EXPECT_EQ(run_program(auto_run, "orphan_ok2").code, 0);
  EXPECT_EQ(run_program(bench + "--backend cpu --fluid --fluid-cell 3 --fluid-solver jacobi", "orphan_ok3").code, 0);
}

// A snapshot a rounding error past the new end time: nothing to do, not "0.100000 is before 0.100000".
TEST(InputContract, TEndWithinAStepOfTheSnapshotIsAccepted) {
  State s = small_state();
  s.time.t = 0.1000000220;  // (the clock is a double in every build)
  s.time.t_end = 0.2;
  s.time.step = 1000;
  s.time.file_index = 3;
  s.time.file_dt = Real(0.05);
  const std::string in = write_input(s, "tend");
  const Outcome ok = run_program(run_args(in, "tend", "--t-end 0.1"), "tend_ok");
  EXPECT_EQ(ok.code, 0) << ok.err;
  const Outcome early = run_program(run_args(in, "tend2", "--t-end 0.09"), "tend_early");
  EXPECT_EQ(early.code, 2) << early.err;
  expect_one_line(early, {"--t-end 0.09", "0.100000022", in});
}

// A Chebyshev pore-pressure solve at the default tolerance (1e-8): a single-precision build
// cannot reach it (below the sweeps' round-off floor) and refuses the run in one line before any
// step, naming the file, fluid/tolerance and the ways out; the file stays readable (info). A
// double build runs it.
TEST(InputContract, ChebyshevToleranceBelowTheRoundOffFloorIsRefusedBeforeTheRun) {
  State s = small_state();
  FluidParams& f = s.params.fluid;
  f.enabled = 1, f.nx = 3, f.ny = 3, f.nz = 3;
  f.eta = Real(1e-3), f.beta_f = Real(4.5e-10), f.k_c = Real(1e-10), f.rho_f = Real(1000);
  f.fixed_porosity = 1;
  f.solver = int32_t(FluidSolver::kChebyshev);
  s.fluid.phi.assign(27, Real(0.4));
  s.fluid.p.assign(27, Real(0));
  const std::string in = write_input(s, "cheb_floor");
  EXPECT_EQ(run_program("info " + q(in), "cheb_floor_info").code, 0);
  const Outcome o = run_program(run_args(in, "cheb_floor"), "cheb_floor");
  if (std::is_same_v<Real, float>) {
    EXPECT_EQ(o.code, 2) << o.err;
    expect_one_line(o, {in, "fluid/tolerance", "below what Chebyshev sweeps reach", "fluid/solver 0 (Jacobi)"});
  } else {
    EXPECT_EQ(o.code, 0) << o.err;
  }
}

// --t-end on a fresh input that leaves no step to take computes nothing: refused, naming the
// option, the input's time and the fix. On a snapshot at its time it is the finished run above.
TEST(InputContract, TEndThatLeavesAFreshInputNothingToRunIsRefused) {
  const std::string in = write_input(small_state(), "tend_fresh");
  for (const char* t_end : {"0", "1e-12"}) {
    SCOPED_TRACE(t_end);
    const Outcome o = run_program(run_args(in, "tend_fresh", std::string("--t-end ") + t_end), "tend_fresh");
    EXPECT_EQ(o.code, 2) << o.err;
    expect_one_line(o, {in, std::string("--t-end ") + t_end, "time/t = 0", "later --t-end"});
  }
  const Outcome ok = run_program(run_args(in, "tend_fresh_ok", "--t-end 1e-4"), "tend_fresh_ok");
  EXPECT_EQ(ok.code, 0) << ok.err;
}

// ---------------------------------------------------------------------------------------------
// Work and memory in proportion to the file.

State wide_state(double lz) {
  State s = small_state();
  s.params.domain.length = test::v3(35.6, 35.6, lz);
  return s;
}

// The contact grid of this domain would hold ~1.6e8 cells; `info` needs none of it.
TEST(InputContract, InfoOnAWideSparseDomainIsCheap) {
  const std::string in = write_input(wide_state(1.0), "wide");
  const Outcome o = run_program("info " + q(in), "wide_info", 20, "ulimit -v 1000000;");
  EXPECT_EQ(o.code, 0) << o.err;
  EXPECT_LT(o.wall_s, 10.0);
}

// A run that needs more than RLIMIT_AS allows is refused before it allocates, naming the file,
// the figure and the limit; never "internal error: std::bad_alloc".
TEST(InputContract, RunBeyondTheAddressSpaceLimitIsRefusedWithTheFigure) {
  const std::string in = write_input(wide_state(3.5), "wide35");
  const Outcome o = run_program(run_args(in, "wide35"), "wide35_run", 20, "ulimit -v 1000000;");
  EXPECT_EQ(o.code, 3) << o.err;
  expect_one_line(o, {in, "not enough memory", "RLIMIT_AS", "contact cells", "larger grains"});
}

// A file whose sections need more memory than the process may take (an unknown section of 256
// MiB of zeros, a sparse file): the failed allocation is reported with the file, exit 3.
TEST(InputContract, AllocationFailureNamesTheFile) {
  std::vector<Section> secs = state_to_sections(small_state());
  const fs::path p = work_dir() / "big_section.bin";
  write_sections(secs, p.string());
  const uint64_t big = uint64_t(256) << 20;
  {
    std::ifstream in(p, std::ios::binary);
    std::vector<unsigned char> b((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    in.close();
    uint32_t n = 0;
    std::memcpy(&n, b.data() + 12, 4);
    ++n;
    std::memcpy(b.data() + 12, &n, 4);
    unsigned char sh[96] = {};
    std::memcpy(sh, "zz/big", 6);
    sh[48] = 7;  // u8
    sh[49] = 1;
    std::memcpy(sh + 56, &big, 8);
    std::memcpy(sh + 88, &big, 8);
    b.insert(b.end(), sh, sh + sizeof sh);
    test::seal_table(b);  // a well-formed table: the size, not damage, is the problem
    std::ofstream out(p, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(b.data()), std::streamsize(b.size()));
  }
  fs::resize_file(p, fs::file_size(p) + big);  // zeros, without writing them
  for (const std::string& args : {"info " + q(p.string()), run_args(p.string(), "big")}) {
    SCOPED_TRACE(args);
    const Outcome o = run_program(args, "big", 20, "ulimit -v 200000;");
    EXPECT_EQ(o.code, 3) << o.err;
    expect_one_line(o, {p.string(), "out of memory"});
  }
}

// ---------------------------------------------------------------------------------------------
// The clock and the schedule of a snapshot far from t = 0.

// At t = 1e12 s the clock's spacing (1.2e-4 s) is far above dt: t + dt == t, the run would
// never advance. Refused up front (read_state, info and run), naming the section.
TEST(InputContract, ClockThatCannotAdvanceIsRefused) {
  State s = small_state();
  s.time.t = Real(1e12);
  s.time.t_end = s.time.t + Real(0.001);
  s.time.file_dt = Real(1e6);
  s.time.step = 10;
  const std::string in = write_input(s, "clock");
  for (const std::string& args : {"info " + q(in), run_args(in, "clock")}) {
    SCOPED_TRACE(args);
    const Outcome o = run_program(args, "clock", 20);
    EXPECT_EQ(o.code, 2) << o.err;
    expect_one_line(o, {in, "section 'time/t'"});
  }
}

}  // namespace
}  // namespace tillsim
