// Several runs in one process (Ensemble): each member's outputs are byte for byte those of its
// run alone on the same backend (CPU, and CUDA where a GPU is usable; members of different sizes, domains, end times, one with the
// fluid, one failing mid-run); a wall-limit stop is continued for the unfinished members only;
// bad inputs and two members of one name are refused before anything is written; the exit status
// of an ensemble; the --inputs list.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "gpu_test_support.h"
#include "test_support.h"
#include "tillsim/error.h"
#include "tillsim/format.h"
#include "tillsim/run.h"
#include "tillsim/run/ensemble.h"
#include "tillsim/run/input_list.h"

namespace tillsim {
namespace {

namespace fs = std::filesystem;

std::string read_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream t;
  t << in.rdbuf();
  return t.str();
}

std::string status_state(const fs::path& status) {
  std::istringstream in(read_bytes(status));
  for (std::string line; std::getline(in, line);)
    if (line.rfind("state ", 0) == 0) return line.substr(6);
  return "<no state>";
}

// The run log without its wall-clock column (the last): what the simulation decides.
std::string log_without_wall_clock(const fs::path& p) {
  std::istringstream in(read_bytes(p));
  std::string out;
  for (std::string line; std::getline(in, line);) out += line.substr(0, line.rfind('\t')) + "\n";
  return out;
}

// The files of a run of `name` in `dir`, by file name: snapshots and the crash file byte for
// byte, the run log without its wall-clock column, the status file's end state (the folder
// written DIR).
std::map<std::string, std::string> outputs_of(const fs::path& dir, const std::string& name) {
  std::map<std::string, std::string> out;
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string f = e.path().filename().string();
    if (f.rfind(name + ".", 0) != 0) continue;
    if (f == name + ".status") {  // (its end state names the files of its own folder)
      std::string state = status_state(e.path());
      for (size_t at; (at = state.find(dir.string())) != std::string::npos;)
        state.replace(at, dir.string().size(), "DIR");
      out[f] = state;
    } else if (f == name + ".log.tsv")
      out[f] = log_without_wall_clock(e.path());
    else
      out[f] = read_bytes(e.path());
  }
  return out;
}

// A settling packing of nx x ny x nz grains run for `steps` steps, a snapshot every `every`.
State member(const std::string& name, uint64_t seed, int nx, int ny, int nz, int steps, int every) {
  State s = test::settling_packing(seed, nx, ny, nz);
  for (Real& r : s.grains.radius) r *= Real(0.9);  // no initial overlaps (a valid fresh input)
  s.name = name;
  s.params.dt = Real(0.07) * test::time_scale(s);
  s.time.file_dt = Real(every * double(s.params.dt));
  s.time.t_end = Real(steps * double(s.params.dt));
  return s;
}

// The inputs written into dir/in; one RunOptions per member writing into `out`.
std::vector<RunOptions> write_members(const std::vector<State>& states, const fs::path& dir, const fs::path& out,
                                      const std::string& backend = "cpu") {
  fs::create_directories(dir / "in");
  std::vector<RunOptions> opts;
  for (const State& s : states) {
    RunOptions o;
    o.input = (dir / "in" / (s.name + ".bin")).string();
    if (!fs::exists(o.input)) write_state(s, o.input);
    o.backend = backend;
    o.output_dir = out.string();
    o.quiet = true;
    o.force = true;  // (each member runs as written: no check of its step or fluid coupling)
    opts.push_back(o);
  }
  return opts;
}

// The outputs of `name` in folders a and b are the same files with the same contents (only the
// names of the files that differ are printed).
void expect_same_outputs(const fs::path& a, const fs::path& b, const std::string& name) {
  const auto x = outputs_of(a, name), y = outputs_of(b, name);
  std::string names_a, names_b;
  for (const auto& [f, text] : x) names_a += f + " ";
  for (const auto& [f, text] : y) names_b += f + " ";
  EXPECT_EQ(names_a, names_b) << name;
  for (const auto& [f, text] : x) {
    const auto it = y.find(f);
    if (it == y.end()) continue;
    if (f.size() > 4 && f.substr(f.size() - 4) == ".bin")
      EXPECT_TRUE(it->second == text) << f << " differs between " << a << " and " << b;
    else
      EXPECT_EQ(it->second, text) << f;
  }
}

// On each backend: the members of one process, each on its own backend object, must not share
// state (on the GPU: streams, graphs, device buffers).
class EnsembleOn : public ::testing::TestWithParam<std::string> {};

TEST_P(EnsembleOn, EveryMemberGivesTheBytesOfItsRunAloneAndAFailureStopsOnlyItsMember) {
  const std::string backend = GetParam();
  if (backend == "cuda") TILLSIM_REQUIRE_GPU();
  const fs::path dir = test::fresh_dir("ensemble_bits_" + backend);
  State fluid = member("wet", 3, 5, 5, 4, 600, 250);
  fluid.params.fluid.enabled = 1;
  fluid.params.fluid.nx = 3, fluid.params.fluid.ny = 3, fluid.params.fluid.nz = 5;
  // The failing member: without its top wall, one more grain thrown up from above the packing
  // leaves the domain near step 300 (a flight that rounding cannot move by 100 steps, unlike the
  // moment a run at too large a step first moves too fast at a check); the watchdog, which looks
  // every 200 steps, stops it at step 400, after the snapshot of step 200.
  State diverging = member("bad", 4, 6, 6, 5, 4000, 200);
  diverging.params.top.mode = int32_t(TopWallMode::kNone);
  {
    const GrainArrays& g = diverging.grains;
    Real top = 0;
    for (size_t i = 0; i < g.size(); ++i) top = std::max(top, g.z[i] + g.radius[i]);
    const Real r = g.radius[0], z = top + 2 * r;
    const Domain& d = diverging.params.domain;
    const double t = 300 * double(diverging.params.dt), rise = double(d.origin.z + d.length.z - z);
    const double v = (rise + 0.5 * 9.81 * t * t) / t;  // m/s up: at the top at t
    ASSERT_LT(v * double(diverging.params.dt), 0.1 * double(r)) << "too fast for the watchdog's motion limit";
    test::add_grain(diverging, test::v3(d.origin.x + d.length.x / 2, d.origin.y + d.length.y / 2, z), r,
                    test::v3(0, 0, v));
  }
  const std::vector<State> states = {member("small", 1, 4, 4, 3, 1000, 200), diverging,
                                     member("large", 2, 7, 6, 5, 700, 300), fluid};
  // Alone, one after another.
  for (const RunOptions& o : write_members(states, dir, dir / "alone", backend)) {
    if (o.input.find("bad.bin") != std::string::npos)
      EXPECT_THROW(run_simulation(o), RunError);
    else
      run_simulation(o);
  }
  // Together.
  const std::vector<MemberResult> res = Ensemble(write_members(states, dir, dir / "together", backend)).run();
  ASSERT_EQ(res.size(), 4u);
  for (size_t i = 0; i < res.size(); ++i) {
    const std::string& name = states[i].name;
    EXPECT_EQ(res[i].name, name);
    EXPECT_EQ(res[i].failed, name == "bad") << name << ": " << res[i].failure;
    EXPECT_GE(outputs_of(dir / "alone", name).size(), 3u) << name;  // snapshots, the status, the run log
    expect_same_outputs(dir / "alone", dir / "together", name);
  }
  EXPECT_NE(res[1].failure.find("watchdog"), std::string::npos) << res[1].failure;
  EXPECT_NE(res[1].failure.find("at step 400"), std::string::npos) << res[1].failure;  // mid-run
  EXPECT_TRUE(fs::exists(dir / "together" / "bad.output00001.bin"));                   // (step 200)
  EXPECT_FALSE(fs::exists(dir / "together" / "bad.output00002.bin"));
  EXPECT_EQ(status_state(dir / "together" / "bad.status").rfind("failed: ", 0), 0u);
  EXPECT_TRUE(fs::exists(dir / "together" / "bad.crash.bin"));
  EXPECT_EQ(status_state(dir / "together" / "large.status"), "finished (t_end)");
  EXPECT_EQ(res[2].summary.steps, 700);
  EXPECT_EQ(ensemble_exit_status(res), kExitRunFailed);
  EXPECT_FALSE(fs::exists(dir / "together" / "small.lock"));
}

INSTANTIATE_TEST_SUITE_P(Backends, EnsembleOn, ::testing::Values(std::string("cpu"), std::string("cuda")),
                         [](const ::testing::TestParamInfo<std::string>& i) { return i.param; });

TEST(Ensemble, AWallLimitStopsTheUnfinishedMembersAndContinueCarriesOnOnlyThem) {
  const fs::path dir = test::fresh_dir("ensemble_wall");
  // "quick" ends within its first chunk; "slow" is stopped by the limit after its first chunk.
  const std::vector<State> states = {member("quick", 1, 4, 4, 3, 100, 100), member("slow", 2, 7, 6, 5, 1000, 200)};
  std::vector<RunOptions> alone = write_members(states, dir, dir / "alone");
  for (RunOptions& o : alone) o.log_every = 200;  // (a chunk ends on each row: "quick" has one chunk)
  for (const RunOptions& o : alone) run_simulation(o);

  std::vector<RunOptions> opts = write_members(states, dir, dir / "together");
  for (RunOptions& o : opts) o.log_every = 200, o.max_wall_s = 1e-6;
  const std::vector<MemberResult> first = Ensemble(opts).run();
  EXPECT_EQ(first[0].summary.stop_reason, "t_end");
  EXPECT_EQ(first[1].summary.stop_reason, "wall limit");
  EXPECT_LT(first[1].summary.steps, 1000);
  EXPECT_EQ(ensemble_exit_status(first), kExitWallLimit);
  const std::string quick_status = read_bytes(dir / "together" / "quick.status");

  for (RunOptions& o : opts) {
    o.max_wall_s = 0;
    o.existing = ExistingOutputs::kContinue;
  }
  const std::vector<MemberResult> second = Ensemble(opts).run();
  EXPECT_TRUE(second[0].summary.already_finished);
  EXPECT_EQ(second[0].summary.steps, 0);
  EXPECT_FALSE(second[1].summary.already_finished);
  EXPECT_EQ(second[1].summary.steps, 1000 - first[1].summary.steps);
  EXPECT_EQ(ensemble_exit_status(second), 0);
  EXPECT_EQ(read_bytes(dir / "together" / "quick.status"), quick_status);  // untouched
  for (const State& s : states) expect_same_outputs(dir / "alone", dir / "together", s.name);
}

// What a refused ensemble leaves in its output folder: nothing of any member.
TEST(Ensemble, ABadInputOrTwoMembersOfOneNameAreRefusedByNameBeforeAnythingIsWritten) {
  const fs::path dir = test::fresh_dir("ensemble_refused");
  const fs::path out = dir / "out";
  std::vector<RunOptions> opts =
      write_members({member("a", 1, 4, 4, 3, 200, 100), member("b", 2, 4, 4, 3, 200, 100)}, dir, out);
  const auto message = [](const std::vector<RunOptions>& o) {
    try {
      Ensemble(o).run();
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("<accepted>");
  };
  const auto written = [&] { return fs::exists(out) && !fs::is_empty(out); };

  std::vector<RunOptions> bad = opts;
  bad.insert(bad.begin() + 1, opts[0]);
  bad[1].input = (dir / "in" / "broken.bin").string();
  std::ofstream(bad[1].input) << "not a tillsim file";
  std::string m = message(bad);
  EXPECT_NE(m.find("broken.bin"), std::string::npos) << m;
  EXPECT_FALSE(written());

  std::vector<RunOptions> twice = opts;
  twice.push_back(opts[0]);
  twice.back().input = (dir / "in" / "a_copy.bin").string();
  fs::copy_file(opts[0].input, twice.back().input);
  m = message(twice);
  for (const char* w : {"a_copy.bin", "meta/name is 'a'", "a.bin"}) EXPECT_NE(m.find(w), std::string::npos) << m;
  EXPECT_FALSE(written());

  // An earlier series of the second member in the way: the first member writes nothing either.
  const fs::path old = out / "b.output00001.bin";
  fs::create_directories(out);
  fs::copy_file(opts[1].input, old);
  m = message(opts);
  EXPECT_NE(m.find("b.output00001.bin"), std::string::npos) << m;
  EXPECT_EQ(std::distance(fs::directory_iterator(out), fs::directory_iterator()), 1);
}

TEST(Ensemble, TheExitStatusIsTheWorstEndOfItsMembers) {
  MemberResult done, walled, signalled, failed, bug;
  done.summary.stop_reason = "t_end";
  walled.summary.stop_reason = "wall limit";
  signalled.summary.stop_reason = "signal";
  signalled.summary.signal = 15;
  failed.failed = true;
  bug.failed = bug.internal = true;
  EXPECT_EQ(ensemble_exit_status({done, done}), 0);
  EXPECT_EQ(ensemble_exit_status({done, walled}), kExitWallLimit);
  EXPECT_EQ(ensemble_exit_status({walled, signalled}), 128 + 15);
  EXPECT_EQ(ensemble_exit_status({signalled, failed, walled}), kExitRunFailed);
  EXPECT_EQ(ensemble_exit_status({failed, bug, done}), kExitInternal);
}

TEST(InputList, PathsOnePerLineRelativeToTheListWithCommentsAndBlankLinesSkipped) {
  const fs::path dir = test::fresh_dir("ensemble_list");
  fs::create_directories(dir / "lists");
  const fs::path list = dir / "lists" / "members.txt";
  std::ofstream(list) << "# the sweep\n\n  a.bin  \nsub/b.bin\r\n   # not this one\n/abs/c.bin\n";
  EXPECT_EQ(read_input_list(list.string()),
            (std::vector<std::string>{(dir / "lists" / "a.bin").string(), (dir / "lists" / "sub" / "b.bin").string(),
                                      "/abs/c.bin"}));
  const fs::path empty = dir / "empty.txt";
  std::ofstream(empty) << "# nothing\n\n";
  for (const fs::path& p : {empty, dir / "missing.txt"}) {
    try {
      read_input_list(p.string());
      ADD_FAILURE() << p << " accepted";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(p.string() + ": --inputs: "), std::string::npos) << e.what();
    }
  }
}

}  // namespace
}  // namespace tillsim
