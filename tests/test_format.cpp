// Binary format: round trips, damaged files, and validation messages (docs/format.md).
#include <gtest/gtest.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <functional>
#include <iterator>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "format_image.h"
#include "state_compare.h"
#include "tillsim/error.h"
#include "tillsim/format.h"
#include "tillsim/validate.h"

using namespace tillsim;

namespace {

std::string temp_path(const std::string& leaf) {
  std::string dir = ::testing::TempDir();
  if (dir.empty() || dir.back() != '/') dir += '/';
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  return dir + "tillsim_fmt_" + std::to_string(::getpid()) + "_" + info->test_suite_name() + "_" + info->name() + "_" +
         leaf;
}

std::vector<unsigned char> slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::vector<unsigned char>(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

void spit(const std::string& path, const std::vector<unsigned char>& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(bytes.data()), std::streamsize(bytes.size()));
}

bool exists(const std::string& path) {
  struct stat sb;
  return ::stat(path.c_str(), &sb) == 0;
}

// Byte offset of a section's header in a file image (walks the headers).
size_t section_offset(const std::vector<unsigned char>& b, const std::string& name) {
  uint32_t n;
  std::memcpy(&n, b.data() + 12, 4);
  size_t off = kFileHeaderBytes;
  for (uint32_t k = 0; k < n; ++k) {
    const std::string nm(reinterpret_cast<const char*>(b.data() + off));
    uint64_t len;
    std::memcpy(&len, b.data() + off + 88, 8);
    if (nm == name) return off;
    off += kSectionHeaderBytes + size_t((len + 7) / 8 * 8);
  }
  ADD_FAILURE() << "no section " << name;
  return 0;
}

// A valid state with random contents in every field.
State random_state(size_t n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  auto any = [&]() {  // a random finite double from its bit pattern (all exponents, subnormals, -0)
    for (;;) {
      uint64_t bits = rng();
      double d;
      std::memcpy(&d, &bits, 8);
      const Real r = Real(d);  // (a float build: values beyond its range would become inf)
      if (std::isfinite(r)) return r;
    }
  };
  State s;
  s.name = "rt-test_01.a";
  s.seed = rng();
  SimParams& p = s.params;
  p.domain.origin = {Real(-0.3 + u(rng)), Real(0.1 * u(rng)), Real(-1.0 + u(rng))};
  p.domain.length = {Real(0.5 + u(rng)), Real(0.5 + u(rng)), Real(1.0 + u(rng))};
  p.domain.periodic_x = 1;
  p.domain.periodic_y = 0;
  p.material = {Real(1e8 * (1 + u(rng))), Real(u(rng)), Real(2000 + 1000 * u(rng)), Real(u(rng))};
  p.gravity = {any(), any(), any()};
  p.bottom_wall = int32_t(rng() % 2);
  p.top.mode = int32_t(TopWallMode::kStress);
  p.top.z = p.domain.origin.z + p.domain.length.z;
  p.top.vz = any();
  p.top.mass = Real(0.1 + u(rng));
  p.top.force = any();
  p.top.sigma0 = any();
  p.top.sigma_amp = any();
  p.top.sigma_freq = any();
  p.top.velocity = any();
  p.top.own_mu = int32_t(seed % 2);  // walls/top/mu written in every other state
  p.top.mu = p.top.own_mu ? Real(u(rng)) : Real(0);
  p.profile.n = 5;
  for (int k = 0; k < 5; ++k) {
    p.profile.y[k] = p.domain.origin.y + p.domain.length.y * Real((k + 0.5 * u(rng)) / 5);  // inside the domain
    p.profile.vx[k] = any();
  }
  p.max_contacts = 20;
  p.dt = Real(1e-5 * u(rng));
  s.time.t = Real(u(rng));
  s.time.t_end = s.time.t + Real(u(rng));
  s.time.file_dt = Real(0.01 + u(rng));
  s.time.step = int64_t(rng() >> 2);
  s.time.file_index = int64_t(rng() >> 40);
  s.time.dt_eps = Real(0.01 + 0.1 * u(rng));
  s.stop = {1, Real(u(rng)), Real(u(rng)), any()};

  GrainArrays& g = s.grains;
  g.resize(n);
  const Vec3 o = p.domain.origin, L = p.domain.length;
  for (size_t i = 0; i < n; ++i) {
    g.x[i] = o.x + L.x * Real(u(rng));
    g.y[i] = o.y + L.y * Real(u(rng));
    g.z[i] = o.z + L.z * Real(u(rng));
    g.radius[i] = Real(0.0005 + 0.001 * u(rng));  // small: random places overlap little (a valid snapshot)
    for (auto* a :
         {&g.vx, &g.vy, &g.vz, &g.wx, &g.wy, &g.wz, &g.ax, &g.ay, &g.az, &g.fx, &g.fy, &g.fz, &g.tx, &g.ty, &g.tz})
      (*a)[i] = any();
    g.flags[i] = uint32_t(rng() % 4);
    g.n_contacts[i] = uint32_t(rng() % 30);
  }
  s.history.clear_for(n);
  for (size_t i = 0; i < n; ++i) {
    const int k = int(rng() % 6);
    for (int j = 0; j < k; ++j) {
      uint32_t q = uint32_t(rng() % n);
      if (q == i) q = kWallPartnerBase + uint32_t(rng() % kMaxWalls);
      s.history.partner.push_back(q);
      s.history.dx.push_back(any());
      s.history.dy.push_back(any());
      s.history.dz.push_back(any());
    }
    s.history.offset[i + 1] = s.history.partner.size();
  }
  return s;
}

// Everything a file holds, bit for bit (state_compare.h).
void expect_same_state(const State& a, const State& b) { test::expect_states_equal(a, b, "", test::kAllParts); }

// Runs f, expects an InputError whose one-line message starts with "where: " and contains every
// piece of `want`.
void expect_input_error(const std::function<void()>& f, const std::string& where, std::vector<std::string> want) {
  try {
    f();
    ADD_FAILURE() << "no InputError; expected one mentioning '" << (want.empty() ? "" : want[0]) << "'";
  } catch (const InputError& e) {
    const std::string msg = e.what();
    EXPECT_EQ(msg.find('\n'), std::string::npos) << "not one line: " << msg;
    EXPECT_EQ(msg.rfind(where + ": ", 0), 0u) << "does not start with the file name: " << msg;
    for (const auto& w : want) EXPECT_NE(msg.find(w), std::string::npos) << "'" << w << "' not in: " << msg;
  }
}

void expect_read_error(const std::string& path, std::vector<std::string> want) {
  expect_input_error([&] { (void)read_state(path); }, path, std::move(want));
}

void expect_invalid(const State& s, std::vector<std::string> want) {
  expect_input_error([&] { validate_state(s, "in.bin"); }, "in.bin", std::move(want));
}

Section* find_section(std::vector<Section>& secs, const std::string& name) {
  for (auto& s : secs)
    if (s.name == name) return &s;
  ADD_FAILURE() << "no section " << name;
  return nullptr;
}

void drop_section(std::vector<Section>& secs, const std::string& name) {
  for (size_t i = 0; i < secs.size(); ++i)
    if (secs[i].name == name) {
      secs.erase(secs.begin() + long(i));
      return;
    }
  ADD_FAILURE() << "no section " << name;
}

constexpr bool kDoubleBuild = sizeof(Real) == sizeof(double);

}  // namespace

// --------------------------------------------------------------------------------------------
// Round trips

TEST(FormatRoundTrip, EveryFieldBitExact) {
  if (!kDoubleBuild) GTEST_SKIP() << "bit-exact round trips hold in the double build only";
  for (uint64_t seed : {1u, 2u, 3u}) {
    const State s = random_state(200 + seed, seed);
    ASSERT_NO_THROW(validate_state(s, "random"));
    const std::string path = temp_path("rt" + std::to_string(seed) + ".bin");
    write_state(s, path);
    EXPECT_FALSE(exists(path + ".tmp"));
    const State r = read_state(path);
    expect_same_state(s, r);
    // A second write of what was read gives the very same bytes.
    const std::string path2 = temp_path("rt" + std::to_string(seed) + "b.bin");
    write_state(r, path2);
    EXPECT_EQ(slurp(path), slurp(path2));
    std::remove(path.c_str());
    std::remove(path2.c_str());
  }
}

// The times and the top wall's position are f64 in the file and double in memory in every build
// (the clock is a double): a value no float can hold comes back with its bits, in the float build too.
TEST(FormatRoundTrip, TimesKeepTheirDoubleBits) {
  State s = random_state(50, 7);
  s.time.t = 1.0 + 0x1p-40;
  s.time.t_end = 2.0 + 0x1p-41;
  s.time.file_dt = 0.1;
  s.stop.below_since = 1.0 + 0x1p-42;
  const double z = s.params.top.z - 0x1p-45;
  s.params.top.z = z;
  ASSERT_NO_THROW(validate_state(s, "times"));
  const std::string path = temp_path("times.bin");
  write_state(s, path);
  const State r = read_state(path);
  std::remove(path.c_str());
  EXPECT_EQ(r.time.t, 1.0 + 0x1p-40);
  EXPECT_EQ(r.time.t_end, 2.0 + 0x1p-41);
  EXPECT_EQ(r.time.file_dt, 0.1);
  EXPECT_EQ(r.stop.below_since, 1.0 + 0x1p-42);
  EXPECT_EQ(r.params.top.z, z);
}

TEST(FormatRoundTrip, LayoutOfHeaderAndSections) {
  const State s = random_state(3, 7);
  const std::string path = temp_path("layout.bin");
  write_state(s, path);
  const auto b = slurp(path);
  ASSERT_GE(b.size(), kFileHeaderBytes);
  EXPECT_EQ(std::memcmp(b.data(), "TILLSIM\0", 8), 0);
  uint32_t version, nsec, table, reserved;
  std::memcpy(&version, b.data() + 8, 4);
  std::memcpy(&nsec, b.data() + 12, 4);
  std::memcpy(&table, b.data() + 16, 4);
  std::memcpy(&reserved, b.data() + 20, 4);
  EXPECT_EQ(version, 2u);
  EXPECT_EQ(nsec, state_to_sections(s).size());
  EXPECT_EQ(table, test::table_crc(b));
  EXPECT_EQ(reserved, 0u);
  const size_t off = section_offset(b, "grains/x");
  EXPECT_EQ(off % 8, 0u);
  EXPECT_EQ(b[off + 48], uint8_t(DType::kF64));
  EXPECT_EQ(b[off + 49], 2);
  uint64_t shape[4], len;
  std::memcpy(shape, b.data() + off + 56, 32);
  std::memcpy(&len, b.data() + off + 88, 8);
  EXPECT_EQ(shape[0], 3u);
  EXPECT_EQ(shape[1], 3u);
  EXPECT_EQ(shape[2], 0u);
  EXPECT_EQ(len, 72u);
  // Interleaved rows: x0 y0 z0 x1 ...
  double row1[3];
  std::memcpy(row1, b.data() + off + kSectionHeaderBytes + 24, 24);
  if (kDoubleBuild) {
    EXPECT_EQ(row1[0], double(s.grains.x[1]));
    EXPECT_EQ(row1[1], double(s.grains.y[1]));
    EXPECT_EQ(row1[2], double(s.grains.z[1]));
  }
  std::remove(path.c_str());
}

TEST(FormatRoundTrip, UnknownSectionIsSkipped) {
  const State s = random_state(10, 11);
  auto secs = state_to_sections(s);
  Section extra;
  extra.name = "fluid/future_field";
  extra.dtype = DType::kF32;
  extra.ndim = 3;
  extra.shape[0] = 2;
  extra.shape[1] = 3;
  extra.shape[2] = 5;
  extra.data.assign(2 * 3 * 5 * 4, 0x5a);
  secs.insert(secs.begin() + 3, extra);
  Section odd = extra;  // an odd byte length exercises the padding
  odd.name = "zz/odd";
  odd.dtype = DType::kU8;
  odd.ndim = 1;
  odd.shape[0] = 13;
  odd.shape[1] = odd.shape[2] = 0;
  odd.data.assign(13, 7);
  secs.push_back(odd);
  const std::string path = temp_path("unknown.bin");
  write_sections(secs, path);
  State r;
  ASSERT_NO_THROW(r = read_state(path));
  if (kDoubleBuild) expect_same_state(s, r);
  EXPECT_EQ(read_sections(path).size(), secs.size());  // the low-level reader keeps them all
  std::remove(path.c_str());
}

TEST(FormatRoundTrip, MissingOptionalSectionsTakeDefaults) {
  const State s = random_state(10, 12);
  auto secs = state_to_sections(s);
  for (const char* name : {"stop/below_since", "params/max_contacts", "grains/velocity", "grains/flags", "gravity",
                           "domain/periodic", "profile/y", "profile/vx", "walls/top/mode", "history/offset",
                           "history/partner", "history/delta_t", "meta/name", "time/t", "params/dt"})
    drop_section(secs, name);
  const std::string path = temp_path("defaults.bin");
  write_sections(secs, path);
  const State r = read_state(path);
  const State d{};  // the defaults
  EXPECT_EQ(r.stop.below_since, d.stop.below_since);
  EXPECT_EQ(r.params.max_contacts, d.params.max_contacts);
  EXPECT_EQ(r.params.domain.periodic_x, 1);
  EXPECT_EQ(r.params.domain.periodic_y, 1);
  EXPECT_EQ(r.params.gravity.z, d.params.gravity.z);
  EXPECT_EQ(r.params.profile.n, 0);
  EXPECT_EQ(r.params.top.mode, int32_t(TopWallMode::kNone));
  EXPECT_EQ(r.name, d.name);
  EXPECT_EQ(r.time.t, Real(0));
  EXPECT_EQ(r.params.dt, Real(0));
  ASSERT_EQ(r.grains.size(), 10u);
  for (size_t i = 0; i < 10; ++i) {
    EXPECT_EQ(r.grains.vx[i], Real(0));
    EXPECT_EQ(r.grains.vz[i], Real(0));
    EXPECT_EQ(r.grains.flags[i], 0u);
  }
  EXPECT_EQ(r.history.offset, std::vector<uint64_t>(11, 0));
  EXPECT_TRUE(r.history.partner.empty());
  std::remove(path.c_str());
}

// walls/top/mu: written exactly when the top wall has its own friction; absent, read as the
// grains' (own_mu = 0), and a file without it is written back byte for byte.
TEST(FormatTopWallFriction, WrittenOnlyWhenTheWallHasItsOwn) {
  State s = random_state(10, 2);  // even seed: the grains' friction
  ASSERT_EQ(s.params.top.own_mu, 0);
  const auto named = [](const std::vector<Section>& secs) {
    return std::count_if(secs.begin(), secs.end(), [](const Section& x) { return x.name == "walls/top/mu"; });
  };
  EXPECT_EQ(named(state_to_sections(s)), 0);
  const std::string path = temp_path("wall_mu_absent.bin");
  write_state(s, path);
  const State r = read_state(path);
  EXPECT_EQ(r.params.top.own_mu, 0);
  const std::string path2 = temp_path("wall_mu_absent2.bin");
  write_state(r, path2);
  EXPECT_EQ(slurp(path), slurp(path2));

  s.params.top.own_mu = 1;
  s.params.top.mu = 0;  // frictionless
  std::vector<Section> secs = state_to_sections(s);
  ASSERT_EQ(named(secs), 1);
  const Section* sec = find_section(secs, "walls/top/mu");
  EXPECT_EQ(sec->dtype, DType::kF64);
  EXPECT_EQ(sec->ndim, 0);
  write_state(s, path);
  const State f = read_state(path);
  EXPECT_EQ(f.params.top.own_mu, 1);
  EXPECT_EQ(f.params.top.mu, Real(0));
  EXPECT_EQ(f.params.material.mu, s.params.material.mu);
  std::remove(path.c_str());
  std::remove(path2.c_str());
}

TEST(FormatRoundTrip, MissingRequiredSectionIsAnError) {
  for (const char* name : {"grains/radius", "grains/x", "domain/length", "material/E", "time/t_end"}) {
    auto secs = state_to_sections(random_state(4, 13));
    drop_section(secs, name);
    const std::string path = temp_path("required.bin");
    write_sections(secs, path);
    expect_read_error(path, {std::string("required section '") + name + "' is missing"});
    std::remove(path.c_str());
  }
}

// --------------------------------------------------------------------------------------------
// Damaged files

class FormatDamage : public ::testing::Test {
 protected:
  void SetUp() override {
    path = temp_path("damage.bin");
    write_state(random_state(50, 21), path);
    bytes = slurp(path);
  }
  void TearDown() override { std::remove(path.c_str()); }
  std::string path;
  std::vector<unsigned char> bytes;
};

TEST_F(FormatDamage, BadMagic) {
  bytes[0] = 'X';
  spit(path, bytes);
  expect_read_error(path, {"not a tillsim file"});
  spit(path, {});
  expect_read_error(path, {"not a tillsim file"});
  spit(path, std::vector<unsigned char>(bytes.begin(), bytes.begin() + 5));
  expect_read_error(path, {"not a tillsim file"});
}

TEST_F(FormatDamage, UnsupportedVersion) {
  const uint32_t v = 3;
  std::memcpy(bytes.data() + 8, &v, 4);
  spit(path, bytes);
  expect_read_error(path, {"unsupported format version 3", "reads versions 1 to 2"});
  const uint32_t z = 0;
  std::memcpy(bytes.data() + 8, &z, 4);
  spit(path, bytes);
  expect_read_error(path, {"unsupported format version 0"});
}

TEST_F(FormatDamage, ChecksumMismatchNamesTheSection) {
  const size_t off = section_offset(bytes, "grains/radius");
  bytes[off + kSectionHeaderBytes + 17] ^= 0x01;
  spit(path, bytes);
  expect_read_error(path, {"section 'grains/radius'", "checksum mismatch"});
}

TEST_F(FormatDamage, TruncatedFileHeader) {
  spit(path, std::vector<unsigned char>(bytes.begin(), bytes.begin() + 12));
  expect_read_error(path, {"truncated", "header"});
}

TEST_F(FormatDamage, TruncatedSectionHeader) {
  const size_t off = section_offset(bytes, "grains/radius");
  spit(path, std::vector<unsigned char>(bytes.begin(), bytes.begin() + long(off) + 40));
  expect_read_error(path, {"truncated", "inside the header of section", "after section 'grains/x'"});
}

TEST_F(FormatDamage, TruncatedPayload) {
  const size_t off = section_offset(bytes, "grains/x");
  spit(path, std::vector<unsigned char>(bytes.begin(), bytes.begin() + long(off + kSectionHeaderBytes) + 100));
  expect_read_error(path, {"truncated", "section 'grains/x'", "payload"});
  // Cut in the last section: only its padding is missing... history/delta_t has no padding, so cut one byte.
  spit(path, std::vector<unsigned char>(bytes.begin(), bytes.end() - 1));
  expect_read_error(path, {"truncated", "section 'history/delta_t'"});
}

TEST_F(FormatDamage, TrailingBytes) {
  bytes.push_back(0);
  spit(path, bytes);
  expect_read_error(path, {"unexpected bytes after the last"});
}

TEST_F(FormatDamage, ByteLengthDisagreesWithShape) {
  const size_t off = section_offset(bytes, "grains/radius");
  uint64_t shape0;
  std::memcpy(&shape0, bytes.data() + off + 56, 8);
  shape0 += 1;
  std::memcpy(bytes.data() + off + 56, &shape0, 8);
  spit(path, bytes);
  expect_read_error(path, {"section table checksum mismatch"});
  test::seal_table(bytes);  // a header written so (not damaged): the structural check names it
  spit(path, bytes);
  expect_read_error(path, {"section 'grains/radius'", "byte length"});
}

TEST_F(FormatDamage, UnknownDtypeCode) {
  const size_t off = section_offset(bytes, "material/E");
  bytes[off + 48] = 99;
  spit(path, bytes);
  expect_read_error(path, {"section table checksum mismatch"});
  test::seal_table(bytes);
  spit(path, bytes);
  expect_read_error(path, {"section 'material/E'", "dtype code 99"});
}

TEST_F(FormatDamage, MissingFile) { expect_read_error(path + ".nope", {"cannot open"}); }

// --------------------------------------------------------------------------------------------
// Inconsistent counts, dtype and shape mismatches (decoder)

class FormatSections : public ::testing::Test {
 protected:
  void SetUp() override {
    path = temp_path("sections.bin");
    state = random_state(20, 31);
    secs = state_to_sections(state);
  }
  void TearDown() override { std::remove(path.c_str()); }
  void expect_error(std::vector<std::string> want) {
    write_sections(secs, path);
    expect_read_error(path, std::move(want));
  }
  std::string path;
  State state;
  std::vector<Section> secs;
};

TEST_F(FormatSections, RadiusCountDiffersFromPositions) {
  Section* r = find_section(secs, "grains/radius");
  r->shape[0] = 19;
  r->data.resize(19 * 8);
  expect_error({"section 'grains/radius'", "has 19", "'grains/x' has 20 rows"});
}

TEST_F(FormatSections, VelocityRowsDifferFromPositions) {
  Section* v = find_section(secs, "grains/velocity");
  v->shape[0] = 21;
  v->data.resize(21 * 24);
  expect_error({"section 'grains/velocity'", "has 21"});
}

TEST_F(FormatSections, HistoryOffsetCount) {
  Section* o = find_section(secs, "history/offset");
  o->shape[0] = 20;
  o->data.resize(20 * 8);
  expect_error({"section 'history/offset'", "has 20"});
}

TEST_F(FormatSections, HistoryOffsetsNotMonotone) {
  Section* o = find_section(secs, "history/offset");
  uint64_t* off = reinterpret_cast<uint64_t*>(o->data.data());
  ASSERT_GT(off[5], 0u);
  off[6] = off[5] - 1;  // grain 5 would end before it starts
  expect_error({"section 'history/offset'", "not monotone"});
}

TEST_F(FormatSections, HistoryLastOffsetNotM) {
  // One more contact entry than the offsets account for.
  Section* p = find_section(secs, "history/partner");
  Section* d = find_section(secs, "history/delta_t");
  const uint32_t wall = kWallPartnerBase;
  p->shape[0] += 1;
  p->data.insert(p->data.end(), reinterpret_cast<const unsigned char*>(&wall),
                 reinterpret_cast<const unsigned char*>(&wall) + 4);
  d->shape[0] += 1;
  d->data.resize(d->data.size() + 24, 0);
  expect_error({"section 'history/offset'", "last offset"});
}

TEST_F(FormatSections, HistoryDeltaRowsDifferFromPartners) {
  Section* d = find_section(secs, "history/delta_t");
  d->shape[0] -= 1;
  d->data.resize(d->shape[0] * 24);
  expect_error({"section 'history/delta_t'", "'history/partner' has"});
}

TEST_F(FormatSections, HistoryPartnerOutOfRange) {
  Section* p = find_section(secs, "history/partner");
  ASSERT_GT(p->shape[0], 0u);
  uint32_t* q = reinterpret_cast<uint32_t*>(p->data.data());
  q[0] = 20;  // == N, not a wall code
  expect_error({"section 'history/partner'", "partner 20"});
  q[0] = kWallPartnerBase - 1;
  expect_error({"section 'history/partner'"});
  q[0] = kNoPartner;
  expect_error({"section 'history/partner'"});
  q[0] = kWallPartnerBase + kWallTop;  // a wall code is fine
  write_sections(secs, path);
  EXPECT_NO_THROW(read_state(path));
}

TEST_F(FormatSections, HistoryWithoutOffsets) {
  drop_section(secs, "history/offset");
  expect_error({"'history/partner' is present but 'history/offset' is missing"});
}

TEST_F(FormatSections, DtypeMismatch) {
  Section* e = find_section(secs, "material/E");
  const float f = 1e8f;
  e->dtype = DType::kF32;
  e->data.assign(reinterpret_cast<const unsigned char*>(&f), reinterpret_cast<const unsigned char*>(&f) + 4);
  expect_error({"section 'material/E'", "dtype f32", "expected f64"});
}

TEST_F(FormatSections, FlagsDtypeMismatch) {
  Section* fl = find_section(secs, "grains/flags");
  fl->dtype = DType::kI32;
  expect_error({"section 'grains/flags'", "dtype i32", "expected u32"});
}

TEST_F(FormatSections, ShapeMismatch) {
  Section* o = find_section(secs, "domain/origin");
  o->shape[0] = 2;
  o->data.resize(16);
  expect_error({"section 'domain/origin'", "shape [2]", "expected f64 with shape [3]"});
}

TEST_F(FormatSections, ScalarGivenAsArray) {
  Section* t = find_section(secs, "time/t");
  t->ndim = 1;
  t->shape[0] = 1;
  expect_error({"section 'time/t'", "expected f64 scalar"});
}

TEST_F(FormatSections, PositionsNotNBy3) {
  Section* x = find_section(secs, "grains/x");
  x->shape[0] = 30;
  x->shape[1] = 2;
  expect_error({"section 'grains/x'", "shape [30,2]"});
}

TEST_F(FormatSections, ProfileTooLong) {
  Section* y = find_section(secs, "profile/y");
  Section* v = find_section(secs, "profile/vx");
  const size_t n = kMaxProfilePoints + 1;
  std::vector<double> ys(n), vs(n, 0.0);
  for (size_t k = 0; k < n; ++k) ys[k] = double(k);
  for (auto [s, src] : {std::pair<Section*, std::vector<double>*>{y, &ys}, {v, &vs}}) {
    s->shape[0] = n;
    s->data.resize(n * 8);
    std::memcpy(s->data.data(), src->data(), n * 8);
  }
  expect_error({"section 'profile/y'", "65 points"});
}

TEST_F(FormatSections, ProfileLengthsDiffer) {
  Section* v = find_section(secs, "profile/vx");
  v->shape[0] -= 1;
  v->data.resize(v->shape[0] * 8);
  expect_error({"section 'profile/vx'"});
}

// Without fluid/enabled the fluid would be off and the file's other fluid sections dropped unread.
TEST(FormatFluidSections, FluidSectionsWithoutEnabledAreRefused) {
  auto secs = state_to_sections(state_with_every_section());
  drop_section(secs, "fluid/enabled");
  const std::string path = temp_path("fluid_no_enabled.bin");
  write_sections(secs, path);
  expect_read_error(path, {"section 'fluid/enabled' is missing", "'fluid/grid'"});
  std::remove(path.c_str());
}

TEST_F(FormatSections, DuplicateSection) {
  secs.push_back(*find_section(secs, "material/mu"));
  expect_error({"section 'material/mu'", "appears twice"});
}

TEST_F(FormatSections, ReadCallsValidation) {
  Section* r = find_section(secs, "grains/radius");
  const double bad = -0.01;
  std::memcpy(r->data.data() + 17 * 8, &bad, 8);
  write_sections(secs, path);
  try {
    (void)read_state(path);
    ADD_FAILURE() << "no error";
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()),
              path + ": section 'grains/radius': grain 17 has radius -0.01 m (must be finite and > 0); fix the input");
  }
  // The unvalidated reader gives the values to a caller that wants to fix them first.
  State s = read_state_unvalidated(path);
  EXPECT_EQ(s.grains.radius[17], Real(bad));
}

// --------------------------------------------------------------------------------------------
// Validation of values

class Validate : public ::testing::Test {
 protected:
  void SetUp() override { s = random_state(30, 41); }
  State s;
};

TEST_F(Validate, RandomStateIsValid) { EXPECT_NO_THROW(validate_state(s, "in.bin")); }

TEST_F(Validate, Radius) {
  s.grains.radius[17] = Real(-0.01);
  expect_invalid(s, {"section 'grains/radius': grain 17 has radius -0.01 m (must be finite and > 0); fix the input"});
  s.grains.radius[17] = 0;
  expect_invalid(s, {"grains/radius", "grain 17"});
  s.grains.radius[17] = std::numeric_limits<Real>::quiet_NaN();
  expect_invalid(s, {"grains/radius", "grain 17", "nan"});
  s.grains.radius[17] = std::numeric_limits<Real>::infinity();
  expect_invalid(s, {"grains/radius", "grain 17", "inf"});
}

TEST_F(Validate, NonFinitePositionsAndVelocities) {
  State t = s;
  t.grains.y[3] = std::numeric_limits<Real>::quiet_NaN();
  expect_invalid(t, {"section 'grains/x'", "grain 3", "position"});
  t = s;
  t.grains.vz[4] = std::numeric_limits<Real>::infinity();
  expect_invalid(t, {"section 'grains/velocity'", "grain 4"});
  t = s;
  t.grains.wx[5] = -std::numeric_limits<Real>::infinity();
  expect_invalid(t, {"section 'grains/angular_velocity'", "grain 5"});
  t = s;
  t.grains.fz[6] = std::numeric_limits<Real>::quiet_NaN();
  expect_invalid(t, {"section 'grains/force'", "grain 6"});
  t = s;
  t.history.dy[0] = std::numeric_limits<Real>::quiet_NaN();
  expect_invalid(t, {"section 'history/delta_t'"});
}

TEST_F(Validate, GrainsOutsideTheDomain) {
  const Domain& d = s.params.domain;  // x periodic, y bounded
  State t = s;
  t.grains.x[2] = d.origin.x + d.length.x;  // periodic: [o, o+L)
  expect_invalid(t, {"section 'grains/x'", "grain 2", "outside the domain", "periodic axis x"});
  t = s;
  t.grains.x[2] = std::nextafter(d.origin.x, Real(-1e9));
  expect_invalid(t, {"grain 2", "outside"});
  t = s;
  t.grains.y[2] = d.origin.y + d.length.y;  // bounded: [o, o+L] is fine
  EXPECT_NO_THROW(validate_state(t, "in.bin"));
  t.grains.y[2] = std::nextafter(d.origin.y + d.length.y, Real(1e9));
  expect_invalid(t, {"grain 2", "outside the domain", "on axis y"});
  t = s;
  t.grains.z[7] = std::nextafter(d.origin.z, Real(-1e9));
  expect_invalid(t, {"grain 7", "z = ", "outside"});
}

TEST_F(Validate, Material) {
  State t = s;
  t.params.material.E = 0;
  expect_invalid(t, {"section 'material/E'", "> 0"});
  t = s;
  t.params.material.E = -1;
  expect_invalid(t, {"material/E"});
  t = s;
  t.params.material.rho_s = 0;
  expect_invalid(t, {"section 'material/rho_s'"});
  t = s;
  t.params.material.mu = Real(-0.1);
  expect_invalid(t, {"section 'material/mu'", ">= 0"});
  t = s;
  t.params.material.mu = 0;
  EXPECT_NO_THROW(validate_state(t, "in.bin"));
}

TEST_F(Validate, MaxContacts) {
  s.params.max_contacts = 0;
  expect_invalid(s, {"section 'params/max_contacts'", "1..256"});
  s.params.max_contacts = 257;
  expect_invalid(s, {"params/max_contacts"});
  s.params.max_contacts = 256;
  EXPECT_NO_THROW(validate_state(s, "in.bin"));
  s.params.max_contacts = 2;  // fewer slots than some grain's history
  expect_invalid(s, {"section 'history/offset'", "more than params/max_contacts = 2"});
}

TEST_F(Validate, Profile) {
  State t = s;
  t.params.profile.y[3] = t.params.profile.y[2];
  expect_invalid(t, {"section 'profile/y'", "strictly increasing", "point 3"});
  t = s;
  t.params.profile.n = kMaxProfilePoints + 1;
  expect_invalid(t, {"section 'profile/y'", "at most 64"});
  t = s;
  t.params.profile.vx[1] = std::numeric_limits<Real>::quiet_NaN();
  expect_invalid(t, {"section 'profile/vx'"});
}

TEST_F(Validate, TopWall) {
  State t = s;
  t.params.top.mode = 4;
  expect_invalid(t, {"section 'walls/top/mode'", "mode 4"});
  t.params.top.mode = -1;
  expect_invalid(t, {"walls/top/mode"});
  t = s;
  t.params.top.mode = int32_t(TopWallMode::kStress);
  t.params.top.mass = 0;
  expect_invalid(t, {"section 'walls/top/mass'", "stress"});
  t.params.top.mode = int32_t(TopWallMode::kVelocity);
  EXPECT_NO_THROW(validate_state(t, "in.bin"));
  t = s;
  t.params.top.own_mu = 1;
  t.params.top.mu = Real(-0.1);
  expect_invalid(t, {"section 'walls/top/mu'", "-0.1", ">= 0", "frictionless"});
  t.params.top.mu = std::numeric_limits<Real>::infinity();
  expect_invalid(t, {"section 'walls/top/mu'", "finite"});
  t.params.top.mu = 0;
  EXPECT_NO_THROW(validate_state(t, "in.bin"));
  t.params.top.own_mu = 0;
  t.params.top.mu = Real(-0.1);  // not used, not written: the wall has the grains' friction
  EXPECT_NO_THROW(validate_state(t, "in.bin"));
}

TEST_F(Validate, Time) {
  State t = s;
  t.params.dt = Real(-1e-6);
  expect_invalid(t, {"section 'params/dt'"});
  t.params.dt = 0;  // automatic
  EXPECT_NO_THROW(validate_state(t, "in.bin"));
  t = s;
  t.time.file_dt = 0;
  expect_invalid(t, {"section 'time/file_dt'", "> 0"});
  t = s;
  t.time.t_end = t.time.t - Real(0.001);
  expect_invalid(t, {"section 'time/t_end'", "before the current time"});
  t.time.t_end = t.time.t;
  EXPECT_NO_THROW(validate_state(t, "in.bin"));
  t.params.dt = Real(1e-4);  // a final snapshot lies up to one step past t_end
  t.time.t_end = t.time.t - Real(0.9e-4);
  EXPECT_NO_THROW(validate_state(t, "in.bin"));
  t.time.t_end = t.time.t - Real(2e-4);
  expect_invalid(t, {"section 'time/t_end'", "before the current time"});
}

TEST_F(Validate, FlagsAndFlagsOfBooleans) {
  State t = s;
  t.grains.flags[1] = 8;
  expect_invalid(t, {"section 'grains/flags'", "grain 1"});
  t = s;
  t.params.domain.periodic_x = 2;
  expect_invalid(t, {"section 'domain/periodic'"});
  t = s;
  t.params.bottom_wall = -1;
  expect_invalid(t, {"section 'walls/bottom'"});
}

TEST_F(Validate, DomainAndName) {
  State t = s;
  t.params.domain.length.y = 0;
  expect_invalid(t, {"section 'domain/length'", "along y"});
  t = s;
  t.name = "a/b";
  expect_invalid(t, {"section 'meta/name'"});
  t.name = "";
  expect_invalid(t, {"section 'meta/name'"});
  t = s;
  t.grains.resize(0);
  t.history.clear_for(0);
  expect_invalid(t, {"section 'grains/x'", "no grains"});
}

// --------------------------------------------------------------------------------------------
// Atomic writes

TEST(FormatWrite, UnwritableDirectoryIsARunError) {
  const std::string path = "/nonexistent-dir-tillsim/sub/x.bin";
  try {
    write_state(random_state(3, 51), path);
    ADD_FAILURE() << "no error";
  } catch (const RunError& e) {
    const std::string msg = e.what();
    EXPECT_EQ(msg.rfind(path + ": cannot write", 0), 0u) << msg;
    EXPECT_EQ(msg.find('\n'), std::string::npos);
  }
}

// A write that fails part-way (here: the file size limit, as a full disk would) throws RunError,
// leaves no temporary file and keeps the old file under the final name unchanged.
TEST(FormatWrite, FailedWriteLeavesTheOldFile) {
  const std::string path = temp_path("atomic.bin");
  const State small = random_state(2, 52);
  write_state(small, path);
  const auto before = slurp(path);
  const State big = random_state(5000, 53);  // ~1.2 MB
  std::fflush(nullptr);
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    std::signal(SIGXFSZ, SIG_IGN);
    struct rlimit rl;
    getrlimit(RLIMIT_FSIZE, &rl);
    rl.rlim_cur = 64 * 1024;
    setrlimit(RLIMIT_FSIZE, &rl);
    int code = 10;
    try {
      write_state(big, path);
      code = 11;  // unexpectedly succeeded
    } catch (const RunError& e) {
      const std::string msg = e.what();
      code = (msg.rfind(path + ": cannot write", 0) == 0 && msg.find('\n') == std::string::npos) ? 0 : 12;
    } catch (...) {
      code = 13;
    }
    _exit(code);
  }
  int status = 0;
  ASSERT_EQ(waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0) << "11: write succeeded, 12: wrong message, 13: wrong exception";
  EXPECT_EQ(slurp(path), before);
  EXPECT_FALSE(exists(path + ".tmp"));
  std::remove(path.c_str());
}
