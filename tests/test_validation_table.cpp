// The validation table: one broken file per rule. Each rule starts from a valid state, breaks one
// field, writes the file, and checks that read_state and the tillsim program (`run` and `info`)
// refuse it with exit code 2 and ONE line that names the section and what to do.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <set>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "test_support.h"
#include "tillsim/error.h"
#include "tillsim/format.h"
#include "tillsim/validate.h"

#ifndef TILLSIM_BIN
#error "TILLSIM_BIN (path of the tillsim program) must be defined by the build"
#endif

namespace tillsim {
namespace {

const Real kNaN = std::numeric_limits<Real>::quiet_NaN();
const Real kInf = std::numeric_limits<Real>::infinity();

// 18 grains on a loose lattice (no overlaps), periodic x/y, bottom wall, stress-controlled top
// wall, a driven top layer with a profile, a little contact history, an explicit stable dt.
State valid_state() {
  State s = test::empty_state({0, 0, 0}, test::v3(0.09, 0.09, 0.2), true);
  s.name = "vt";
  s.params.material.E = Real(1e7);
  s.params.material.mu = Real(0.5);
  s.params.gravity = test::v3(0, 0, -9.81);
  s.params.bottom_wall = 1;
  s.params.top.mode = int32_t(TopWallMode::kStress);
  s.params.top.z = Real(0.15);
  s.params.top.mass = Real(1);
  s.params.top.sigma0 = Real(1000);
  s.params.profile.n = 2;
  s.params.profile.y[0] = Real(0.02), s.params.profile.vx[0] = 0;
  s.params.profile.y[1] = Real(0.07), s.params.profile.vx[1] = Real(0.01);
  for (int k = 0; k < 2; ++k)
    for (int j = 0; j < 3; ++j)
      for (int i = 0; i < 3; ++i)
        test::add_grain(s, test::v3(0.015 + 0.03 * i, 0.015 + 0.03 * j, 0.011 + 0.03 * k), Real(0.01),
                        test::v3(0.001, 0, 0), k == 1 ? kFlagDriven : kFlagFree);
  // History: grain 0 with grain 1 and the bottom wall, grain 1 with grain 0.
  ContactHistory& h = s.history;
  h.partner = {1, kWallPartnerBase + uint32_t(kWallBottom), 0};
  h.dx = {Real(1e-6), 0, Real(-1e-6)};
  h.dy = {0, 0, 0};
  h.dz = {0, 0, 0};
  for (size_t i = 0; i < h.offset.size(); ++i) h.offset[i] = i == 0 ? 0 : (i == 1 ? 2 : 3);
  s.time.t = 0;
  s.time.t_end = Real(0.002);
  s.time.file_dt = Real(0.001);
  s.params.dt = Real(0.05) * test::time_scale(s);
  return s;
}

void enable_fluid(State& s) {
  s.params.fluid.enabled = 1;
  s.params.fluid.nx = 3, s.params.fluid.ny = 3, s.params.fluid.nz = 6;
}

struct Rule {
  const char* name;     // test name
  const char* section;  // the section the message must name
  const char* hint;     // a piece of the message saying what is wrong / what to do
  std::function<void(State&)> breaks;
  bool run_only = false;  // a setting only `tillsim run` checks (read_state accepts the file)
};

std::vector<Rule> rules() {
  using S = State&;
  return {
      {"NameCharacters", "meta/name", "is not usable", [](S s) { s.name = "a b/c"; }},
      {"TimeNegative", "time/t", "must be finite and >= 0", [](S s) { s.time.t = -1; }},
      {"TimeEndNaN", "time/t_end", "is not finite", [](S s) { s.time.t_end = kNaN; }},
      {"TimeEndBeforeTime", "time/t_end", "is before the current time", [](S s) { s.time.t = 1, s.time.t_end = 0.5; }},
      {"FileDtZero", "time/file_dt", "must be finite and > 0", [](S s) { s.time.file_dt = 0; }},
      {"DtEpsZero", "time/dt_eps", "must be finite and > 0", [](S s) { s.time.dt_eps = 0; }},
      {"StepNegative", "time/step", "must be >= 0", [](S s) { s.time.step = -3; }},
      {"FileIndexNegative", "time/file_index", "must be >= 0", [](S s) { s.time.file_index = -1; }},
      {"DtNegative", "params/dt", "0 means automatic", [](S s) { s.params.dt = -1e-6; }},
      {"DtLongerThanFileDt", "params/dt", "longer than the snapshot interval",
       [](S s) { s.time.file_dt = s.params.dt / 2; }},
      {"TooManySteps", "time/t_end", "more than 9e15 steps", [](S s) { s.time.t_end = Real(1e30); }},
      {"MaxContactsZero", "params/max_contacts", "must be 1..256", [](S s) { s.params.max_contacts = 0; }},
      {"MaxContactsHuge", "params/max_contacts", "must be 1..256", [](S s) { s.params.max_contacts = 300; }},
      {"YoungsModulusZero", "material/E", "must be finite and > 0", [](S s) { s.params.material.E = 0; }},
      {"FrictionNegative", "material/mu", "must be finite and >= 0", [](S s) { s.params.material.mu = Real(-0.1); }},
      {"DensityNaN", "material/rho_s", "must be finite and > 0", [](S s) { s.params.material.rho_s = kNaN; }},
      {"DampingNegative", "material/gamma_n", "must be finite and >= 0", [](S s) { s.params.material.gamma_n = -1; }},
      {"OriginInf", "domain/origin", "is not finite", [](S s) { s.params.domain.origin.y = kInf; }},
      {"LengthZero", "domain/length", "length along x", [](S s) { s.params.domain.length.x = 0; }},
      {"PeriodicNotBoolean", "domain/periodic", "must be 0 or 1", [](S s) { s.params.domain.periodic_y = 2; }},
      {"CellGridOverflows32Bit", "domain/length", "32-bit cell indices",
       [](S s) {
         s.params.domain.length = test::v3(1000, 1000, 1000);
         s.params.top.mode = int32_t(TopWallMode::kNone);
       }},
      {"GravityNaN", "gravity", "is not finite", [](S s) { s.params.gravity.z = kNaN; }},
      {"BottomWallNotBoolean", "walls/bottom", "must be 0 or 1", [](S s) { s.params.bottom_wall = 2; }},
      {"TopWallModeUnknown", "walls/top/mode", "must be 0 none, 1 fixed, 2 stress or 3 velocity",
       [](S s) { s.params.top.mode = 7; }},
      {"TopWallZNaN", "walls/top/z", "is not finite", [](S s) { s.params.top.z = kNaN; }},
      {"TopWallVelocityInf", "walls/top/vz", "is not finite", [](S s) { s.params.top.vz = kInf; }},
      {"TopWallMassZero", "walls/top/mass", "must be > 0", [](S s) { s.params.top.mass = 0; }},
      {"TopWallBelowBottom", "walls/top/z", "is not above the domain bottom",
       [](S s) { s.params.top.z = Real(-0.01); }},
      {"TopWallStressNaN", "walls/top/sigma0", "is not finite", [](S s) { s.params.top.sigma0 = kNaN; }},
      {"TopWallFrictionNegative", "walls/top/mu", "must be finite and >= 0; 0: frictionless",
       [](S s) { s.params.top.own_mu = 1, s.params.top.mu = Real(-0.5); }},
      {"TopWallFrictionInf", "walls/top/mu", "inf of the top wall (must be finite",
       [](S s) { s.params.top.own_mu = 1, s.params.top.mu = kInf; }},
      {"ProfileYNaN", "profile/y", "must be finite", [](S s) { s.params.profile.y[1] = kNaN; }},
      {"ProfileVxInf", "profile/vx", "must be finite", [](S s) { s.params.profile.vx[0] = kInf; }},
      {"ProfileNotSorted", "profile/y", "not strictly increasing", [](S s) { s.params.profile.y[1] = Real(0.01); }},
      {"ProfileOutsideDomain", "profile/y", "outside the domain", [](S s) { s.params.profile.y[1] = Real(0.5); }},
      {"StopEnabledNotBoolean", "stop/enabled", "must be 0 or 1", [](S s) { s.stop.enabled = 3; }},
      {"StopRateNegative", "stop/rate", "must be finite and >= 0", [](S s) { s.stop.rate = -1; }},
      {"StopHoldNegative", "stop/hold_time", "must be finite and >= 0", [](S s) { s.stop.hold_time = -1; }},
      {"StopBelowSinceNaN", "stop/below_since", "is not finite", [](S s) { s.stop.below_since = kNaN; }},
      {"RadiusNegative", "grains/radius", "grain 3 has radius -0.01 m (must be finite and > 0)",
       [](S s) { s.grains.radius[3] = Real(-0.01); }},
      {"RadiusZero", "grains/radius", "(must be finite and > 0)", [](S s) { s.grains.radius[5] = 0; }},
      {"PositionNaN", "grains/x", "grain 2 has position", [](S s) { s.grains.y[2] = kNaN; }},
      {"PositionOutsideZ", "grains/x", "outside the domain", [](S s) { s.grains.z[4] = Real(0.3); }},
      {"PositionOutsidePeriodicX", "grains/x", "on periodic axis x", [](S s) { s.grains.x[4] = Real(0.09); }},
      {"VelocityNaN", "grains/velocity", "grain 4 has velocity", [](S s) { s.grains.vz[4] = kNaN; }},
      {"AngularVelocityInf", "grains/angular_velocity", "(must be finite)", [](S s) { s.grains.wx[0] = kInf; }},
      {"AngularPositionNaN", "grains/angular_position", "(must be finite)", [](S s) { s.grains.az[1] = kNaN; }},
      {"ForceNaN", "grains/force", "(must be finite)", [](S s) { s.grains.fx[7] = kNaN; }},
      {"TorqueInf", "grains/torque", "(must be finite)", [](S s) { s.grains.ty[7] = -kInf; }},
      {"FlagsUnknownBit", "grains/flags", "unknown flag bits", [](S s) { s.grains.flags[2] = 4; }},
      {"InitialOverlapWorstPair", "grains/x", "grains 0 and 1 overlap by 20% of the smaller radius",
       [](S s) {
         s.grains.x[1] = s.grains.x[0] + Real(0.018);  // 0.002 m = 20% of r
         s.grains.x[2] = s.grains.x[0] + Real(0.05);   // (and no new overlap with grain 2)
       }},
      {"SnapshotGrainDroppedOntoAnother", "grains/x", "grains 0 and 1 overlap by 120% of the smaller radius",
       [](S s) {
         s.time.step = 100;  // a snapshot: the start's tighter bound does not apply
         s.grains.x[1] = s.grains.x[0] + Real(0.008);
         s.grains.x[2] = s.grains.x[0] + Real(0.05);
       }},
      {"InitialOverlapWithWall", "grains/x", "grain 6 overlaps the bottom wall",
       [](S s) { s.grains.z[6] = Real(0.009); }},
      {"HistoryOffsetsNotMonotone", "history/offset", "not monotone",
       [](S s) { s.history.offset[1] = 3, s.history.offset[2] = 2, s.history.partner[2] = 5; }},
      {"HistoryTooManyPerGrain", "history/offset", "more than params/max_contacts",
       [](S s) { s.params.max_contacts = 1; }},
      {"HistoryPartnerOutOfRange", "history/partner", "must be another grain id",
       [](S s) { s.history.partner[0] = 99; }},
      {"HistoryPartnerItself", "history/partner", "must be another grain id", [](S s) { s.history.partner[0] = 0; }},
      {"HistoryDeltaNaN", "history/delta_t", "entry 2 has tangential displacement",
       [](S s) { s.history.dy[2] = kNaN; }},
      {"DtAboveStabilityBound", "params/dt", "stability bound",
       [](S s) { s.params.dt = Real(0.5) * test::time_scale(s); }, true},
      {"DtEpsAboveStabilityBound", "time/dt_eps", "dt_eps <= 0.2", [](S s) { s.params.dt = 0, s.time.dt_eps = 0.5; },
       true},
      {"FluidEnabledNotBoolean", "fluid/enabled", "must be 0 or 1",
       [](S s) { enable_fluid(s), s.params.fluid.enabled = 2; }},
      {"FluidGridTooFewCells", "fluid/grid", "at least 3 cells", [](S s) { enable_fluid(s), s.params.fluid.ny = 2; }},
      {"FluidCellsSmallerThanGrains", "fluid/grid", "smaller than the largest grain diameter",
       [](S s) { enable_fluid(s), s.params.fluid.nz = 40; }},
      {"FluidViscosityZero", "fluid/eta", "must be finite and > 0",
       [](S s) { enable_fluid(s), s.params.fluid.eta = 0; }},
      {"FluidPorosityClamp", "fluid/phi_min", "0 < phi_min < phi_max < 1",
       [](S s) { enable_fluid(s), s.params.fluid.phi_min = Real(0.95); }},
      {"FluidSideBcUnknown", "fluid/side_bc", "must be 0 or 1",
       [](S s) { enable_fluid(s), s.params.fluid.side_bc_x = 2; }},
      {"FluidNDemZero", "fluid/n_dem", "must be >= 1", [](S s) { enable_fluid(s), s.params.fluid.n_dem = 0; }},
      {"FluidGrainForceNaN", "fluid/grain_force", "grain 5 has fluid force",
       [](S s) {
         enable_fluid(s);
         for (std::vector<Real>* a : {&s.fluid.grain_fx, &s.fluid.grain_fy, &s.fluid.grain_fz})
           a->assign(s.grains.size(), Real(0));
         s.fluid.grain_fy[5] = kNaN;
       }},
      {"FluidGrainLoadInf", "fluid/grain_load", "grain 2 has vertical contact load",
       [](S s) {
         enable_fluid(s);
         s.fluid.grain_load.assign(s.grains.size(), Real(0));
         s.fluid.grain_load[2] = kInf;
       }},
      {"ClockCannotAdvance", "time/t", "does not advance the clock",
       [](S s) {
         s.time.t = Real(1e12), s.time.t_end = s.time.t + Real(0.001), s.time.file_dt = Real(1e6);
         s.time.step = 10;
       }},
      {"TooManySnapshots", "time/file_dt", "snapshots",
       [](S s) { s.time.file_dt = s.params.dt, s.time.t_end = Real(2e8) * s.params.dt; }},
      {"PeriodicBoxShorterThanThreeCells", "domain/length", "3 contact cells",
       [](S s) {
         s.params.domain.length.x = Real(0.05);
         for (Real& x : s.grains.x) x = std::fmod(x, Real(0.05));
       }},
      {"RadiusHuge", "domain/length", "3 contact cells", [](S s) { s.grains.radius[3] = Real(1e12); }},
      {"GrainsOnOnePoint", "grains/x", "overlaps more than params/max_contacts",
       [](S s) {
         s.time.step = 100;
         s.params.max_contacts = 8;
         for (size_t i = 0; i < s.grains.size(); ++i) s.grains.x[i] = s.grains.y[i] = s.grains.z[i] = Real(0.05);
       }},
  };
}

std::filesystem::path work_dir() {
  static const std::filesystem::path d = test::fresh_dir("vt");
  return d;
}

struct Outcome {
  int code = -1;
  std::string err;
};

// Runs the tillsim program with `args`, returns its exit code and stderr.
Outcome run_program(const std::string& args, const std::string& tag) {
  const auto err = work_dir() / (tag + ".stderr");
  const std::string cmd = std::string("'") + TILLSIM_BIN + "' " + args + " >/dev/null 2>'" + err.string() + "'";
  const int st = std::system(cmd.c_str());
  Outcome o;
  o.code = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  std::ifstream f(err);
  std::stringstream b;
  b << f.rdbuf();
  o.err = b.str();
  return o;
}

void expect_one_line(const std::string& what, const Rule& r, const std::string& text) {
  SCOPED_TRACE(what);
  const std::string t = text.size() && text.back() == '\n' ? text.substr(0, text.size() - 1) : text;
  EXPECT_EQ(t.find('\n'), std::string::npos) << "more than one line: " << text;
  EXPECT_NE(t.find(std::string("section '") + r.section + "'"), std::string::npos) << t;
  EXPECT_NE(t.find(r.hint), std::string::npos) << t;
  EXPECT_TRUE(t.find("fix the input") != std::string::npos || t.find(" use ") != std::string::npos) << t;
}

class ValidationTable : public ::testing::TestWithParam<Rule> {};

TEST(ValidationTableBase, ValidStateIsAcceptedEverywhere) {
  const State s = valid_state();
  ASSERT_NO_THROW(validate_state(s, "base"));
  const auto file = work_dir() / "base.bin";
  write_state(s, file.string());
  EXPECT_NO_THROW(read_state(file.string()));
  const Outcome info = run_program("info '" + file.string() + "'", "base_info");
  EXPECT_EQ(info.code, 0) << info.err;
  State fl = s;
  enable_fluid(fl);
  EXPECT_NO_THROW(validate_state(fl, "base+fluid"));
  const Outcome run = run_program(
      "run '" + file.string() + "' --backend cpu --quiet --output-dir '" + (work_dir() / "out_base").string() + "'",
      "base_run");
  EXPECT_EQ(run.code, 0) << run.err;
}

TEST_P(ValidationTable, RefusedWithOneLine) {
  const Rule& r = GetParam();
  State s = valid_state();
  r.breaks(s);
  const auto file = work_dir() / (std::string(r.name) + ".bin");
  ASSERT_NO_THROW(write_state(s, file.string()));
  const std::string out = (work_dir() / (std::string("out_") + r.name)).string();

  if (r.run_only) {
    EXPECT_NO_THROW(read_state(file.string()));
  } else {
    try {
      read_state(file.string());
      ADD_FAILURE() << "read_state accepted the file";
    } catch (const InputError& e) {
      expect_one_line("read_state", r, e.what());
      EXPECT_EQ(std::string(e.what()).rfind(file.string(), 0), 0u) << "must start with the file: " << e.what();
    }
    const Outcome info = run_program("info '" + file.string() + "'", std::string(r.name) + "_info");
    EXPECT_EQ(info.code, 2) << info.err;
    expect_one_line("tillsim info", r, info.err);
  }
  const Outcome run = run_program("run '" + file.string() + "' --backend cpu --quiet --output-dir '" + out + "'",
                                  std::string(r.name) + "_run");
  EXPECT_EQ(run.code, 2) << run.err;
  expect_one_line("tillsim run", r, run.err);
  EXPECT_FALSE(std::filesystem::exists(out)) << "a refused input must not start a run";
}

INSTANTIATE_TEST_SUITE_P(Rules, ValidationTable, ::testing::ValuesIn(rules()),
                         [](const ::testing::TestParamInfo<Rule>& i) { return std::string(i.param.name); });

// The backend flags of `tillsim run`: a bad name is a usage error naming the flag and the accepted
// values; --memory-limit reaches the CPU backend's memory check; --backend auto accepts the CUDA
// backend's choices (the CPU backend it falls back to ignores them; --backend cpu refuses them:
// InputContract.OptionsWithoutTheOptionTheyBelongToAreRefused).
TEST(ValidationTableBase, BackendFlags) {
  const auto file = work_dir() / "flags.bin";
  write_state(valid_state(), file.string());
  const std::string run =
      "run '" + file.string() + "' --backend cpu --quiet --output-dir '" + (work_dir() / "out_flags").string() + "' ";
  const Outcome bad = run_program(run + "--gather lane8", "flags_bad_gather");
  EXPECT_NE(bad.code, 0);
  EXPECT_NE(bad.err.find("--gather 'lane8': use one of auto, thread, warp, lanes16, lanes8"), std::string::npos)
      << bad.err;
  const Outcome solve = run_program(run + "--fluid-solve fast", "flags_bad_solve");
  EXPECT_NE(solve.code, 0);
  EXPECT_NE(solve.err.find("--fluid-solve 'fast': use one of auto, shared, block, sweeps"), std::string::npos)
      << solve.err;
  const Outcome tight = run_program(run + "--memory-limit 4096", "flags_memory");
  EXPECT_EQ(tight.code, 3) << tight.err;
  EXPECT_NE(tight.err.find("not enough memory"), std::string::npos) << tight.err;
  const std::string run_auto = "run '" + file.string() + "' --backend auto --quiet --output-dir '" +
                               (work_dir() / "out_flags_auto").string() + "' ";
  const Outcome all = run_program(run_auto +
                                      "--gather warp --fluid-solve sweeps --no-graphs --watchdog-scan host "
                                      "--memory-limit 1000000000 --device 0",
                                  "flags_all");
  EXPECT_EQ(all.code, 0) << all.err;
}

// A valid state that writes every floating-point section of the format: the fluid with all its
// cell fields and per-grain fields, a profile and a contact history.
State state_with_every_section() {
  State s = valid_state();
  s.params.top.own_mu = 1, s.params.top.mu = Real(0.1);  // walls/top/mu
  enable_fluid(s);
  const FluidParams& f = s.params.fluid;
  const size_t nc = size_t(f.nx) * size_t(f.ny) * size_t(f.nz), n = s.grains.size();
  FluidState& fl = s.fluid;
  for (std::vector<Real>* a : {&fl.p, &fl.dphi_dt, &fl.k, &fl.vx, &fl.vy, &fl.vz}) a->assign(nc, Real(1e-3));
  fl.phi.assign(nc, Real(0.4));
  for (std::vector<Real>* a : {&fl.grain_fx, &fl.grain_fy, &fl.grain_fz, &fl.grain_load}) a->assign(n, Real(1e-4));
  return s;
}

struct Poison {
  std::string section;
  bool last;  // NaN in the last entry, else -inf in the first
};

// Every f64 section of that state, twice: NaN in its last entry, -inf in its first.
std::vector<Poison> floating_sections() {
  std::vector<Poison> out;
  for (const Section& sec : state_to_sections(state_with_every_section()))
    if (sec.dtype == DType::kF64)
      for (bool last : {true, false}) out.push_back({sec.name, last});
  return out;
}

class FiniteEverywhere : public ::testing::TestWithParam<Poison> {};

// "Finite values everywhere": a non-finite value in any floating-point section (with a correct
// checksum) is refused by read_state, naming the section and, for an array, the entry's index
// (the grain, cell, point or history entry).
TEST_P(FiniteEverywhere, NonFiniteValueIsRefused) {
  const Poison& p = GetParam();
  ASSERT_NO_THROW(validate_state(state_with_every_section(), "every section"));
  std::vector<Section> secs = state_to_sections(state_with_every_section());
  const Section* target = nullptr;
  for (Section& sec : secs)
    if (sec.name == p.section) {
      const uint64_t k = p.last ? sec.count() - 1 : 0;
      const double v = p.last ? std::numeric_limits<double>::quiet_NaN() : -std::numeric_limits<double>::infinity();
      std::memcpy(sec.data.data() + 8 * k, &v, sizeof v);
      target = &sec;
    }
  ASSERT_NE(target, nullptr);
  const uint64_t k = p.last ? target->count() - 1 : 0;
  // Rows of (n,3) sections and [Z,Y,X,3] cells are named by their first index (grain, cell, entry).
  const bool rows_of_3 = (target->ndim == 2 && target->shape[1] == 3) || target->ndim == 4;
  const uint64_t row = rows_of_3 ? k / 3 : k;
  const bool indexed = target->ndim > 0 && !(target->ndim == 1 && target->shape[0] <= 3);
  const auto file = work_dir() / ("poison_" + std::to_string(std::hash<std::string>()(p.section)) + (p.last ? "_l" : "_f") +
                                  ".bin");
  write_sections(secs, file.string());
  try {
    read_state(file.string());
    ADD_FAILURE() << "read_state accepted a non-finite value in " << p.section;
  } catch (const InputError& e) {
    const std::string m = e.what();
    EXPECT_EQ(m.find('\n'), std::string::npos) << m;
    EXPECT_NE(m.find(file.string()), std::string::npos) << m;
    EXPECT_NE(m.find("section '" + p.section + "'"), std::string::npos) << m;
    EXPECT_NE(m.find("finite"), std::string::npos) << m;
    if (indexed) {
      EXPECT_NE(m.find(" " + std::to_string(row) + " "), std::string::npos) << "index " << row << ": " << m;
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Sections, FiniteEverywhere, ::testing::ValuesIn(floating_sections()),
                         [](const ::testing::TestParamInfo<Poison>& i) {
                           std::string n = i.param.section + (i.param.last ? "_NaNLast" : "_MinusInfFirst");
                           for (char& c : n)
                             if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
                           return n;
                         });

TEST(ValidationTableBase, EveryFloatingSectionIsPoisoned) {
  std::set<std::string> names;
  for (const Poison& p : floating_sections()) names.insert(p.section);
  for (const char* s : {"time/t", "grains/x", "history/delta_t", "fluid/pressure", "fluid/velocity",
                        "fluid/grain_force", "fluid/grain_load", "profile/y", "walls/top/velocity", "walls/top/mu"})
    EXPECT_EQ(names.count(s), 1u) << s;
}

TEST(ValidationTableBase, EveryRuleHasAUniqueName) {
  std::set<std::string> names;
  for (const Rule& r : rules()) EXPECT_TRUE(names.insert(r.name).second) << r.name;
  EXPECT_GE(names.size(), 60u);
}

}  // namespace
}  // namespace tillsim
