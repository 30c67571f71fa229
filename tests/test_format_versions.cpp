// Format versions (docs/format.md): version 2's section-table checksum, version-1 files still read,
// and the warning for an unknown section name one edit away from a known one.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>
#include <vector>

#include "format_image.h"
#include "state_compare.h"
#include "test_support.h"
#include "tillsim/error.h"
#include "tillsim/format.h"
#include "tillsim/physics/walls.h"

#ifndef TILLSIM_FIXTURE_DIR
#error "TILLSIM_FIXTURE_DIR (tests/fixtures) must be defined by the build"
#endif
#ifndef TILLSIM_BIN
#error "TILLSIM_BIN (path of the tillsim program) must be defined by the build"
#endif

namespace tillsim {
namespace {

using Bytes = std::vector<unsigned char>;

const std::string kV1Fixture = std::string(TILLSIM_FIXTURE_DIR) + "/format_v1_small.bin";

Bytes slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return Bytes(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

// Writes b to a new file under path (removed first: ext4 flushes a file truncated and rewritten).
void spit(const std::string& path, const Bytes& b) {
  std::filesystem::remove(path);
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(b.data()), std::streamsize(b.size()));
}

uint32_t u32_at(const Bytes& b, size_t off) {
  uint32_t v;
  std::memcpy(&v, b.data() + off, 4);
  return v;
}

std::filesystem::path work_dir() {
  static const std::filesystem::path d = test::fresh_dir("format_versions");
  return d;
}

std::string temp_file(const std::string& leaf) { return (work_dir() / leaf).string(); }

// Replaces the one occurrence of `from` in b by `to` (same length); fails when not exactly one.
void replace_once(Bytes& b, const std::string& from, const std::string& to) {
  ASSERT_EQ(from.size(), to.size());
  const std::string s(b.begin(), b.end());
  const size_t at = s.find(from);
  ASSERT_NE(at, std::string::npos) << from;
  ASSERT_EQ(s.find(from, at + 1), std::string::npos) << from << " occurs twice";
  std::memcpy(b.data() + at, to.data(), to.size());
}

// 3 grains at rest but for grains/velocity, which a lost section would silently zero.
State moving_state() {
  State s = test::empty_state({0, 0, 0}, test::v3(0.1, 0.1, 0.1), true);
  s.name = "versions";
  s.params.gravity = test::v3(0, 0, -9.81);
  s.params.bottom_wall = 1;
  for (int i = 0; i < 3; ++i)
    test::add_grain(s, test::v3(0.02 + 0.03 * i, 0.05, 0.05), Real(0.01), test::v3(0.1 * (i + 1), -0.05, 0.2));
  s.time.t_end = Real(0.01);
  s.time.file_dt = Real(0.005);
  return s;
}

struct Outcome {
  int code = -1;
  std::string err;
};

// `tillsim info FILE`: its exit code and stderr.
Outcome run_info(const std::string& file) {
  const std::string err = file + ".stderr";
  const std::string cmd = std::string("'") + TILLSIM_BIN + "' info '" + file + "' >/dev/null 2>'" + err + "'";
  const int st = std::system(cmd.c_str());
  Outcome o;
  o.code = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  std::ifstream f(err);
  std::stringstream b;
  b << f.rdbuf();
  o.err = b.str();
  return o;
}

// --------------------------------------------------------------------------------------------
// Version 2: the section table is checksummed

TEST(FormatVersion2, WriterWritesVersion2AndTheTableChecksum) {
  const std::string path = temp_file("v2.bin");
  write_state(moving_state(), path);
  const Bytes b = slurp(path);
  ASSERT_GE(b.size(), kFileHeaderBytes);
  EXPECT_EQ(kFormatVersion, 2u);
  EXPECT_EQ(u32_at(b, 8), 2u);
  EXPECT_EQ(u32_at(b, 16), test::table_crc(b));
  EXPECT_EQ(u32_at(b, 20), 0u);  // reserved
}

// A flipped byte in a section name used to turn grains/velocity into an unknown section that was
// skipped: the grains started at rest and nothing said so.
TEST(FormatVersion2, FlippedSectionNameIsRefused) {
  const std::string path = temp_file("flipped_name.bin");
  write_state(moving_state(), path);
  Bytes b = slurp(path);
  replace_once(b, std::string("grains/velocity\0", 16), std::string("grains/velocitx\0", 16));
  spit(path, b);
  try {
    (void)read_state(path);
    ADD_FAILURE() << "a damaged section name was read";
  } catch (const InputError& e) {
    const std::string m = e.what();
    EXPECT_EQ(m.rfind(path + ": ", 0), 0u) << m;
    EXPECT_NE(m.find("section table checksum mismatch"), std::string::npos) << m;
    EXPECT_EQ(m.find('\n'), std::string::npos) << m;
  }
  const Outcome o = run_info(path);
  EXPECT_EQ(o.code, 2) << o.err;
  EXPECT_NE(o.err.find("section table checksum mismatch"), std::string::npos) << o.err;
}

// Every byte of a version-2 file is checked: headers by the table checksum (and the structural
// checks), payloads by their CRC32, padding by being zero. A one-bit change anywhere is refused.
TEST(FormatVersion2, EveryOneBitChangeIsRefused) {
  const std::string good = temp_file("every_bit_good.bin"), path = temp_file("every_bit.bin");
  write_state(moving_state(), good);
  const Bytes b = slurp(good);
  int accepted = 0;
  for (size_t off = 0; off < b.size(); ++off) {
    Bytes m = b;
    m[off] ^= uint8_t(1u << (off % 8));
    spit(path, m);
    try {
      (void)read_sections(path);
      if (accepted++ < 10) ADD_FAILURE() << "a change of byte " << off << " was accepted";
    } catch (const InputError&) {}
  }
  EXPECT_EQ(accepted, 0);
}

TEST(FormatVersion2, NonZeroPaddingIsRefused) {
  const std::string path = temp_file("padding.bin");
  write_state(moving_state(), path);  // meta/name "versions": 8 bytes, so use an odd extra section
  std::vector<Section> secs = read_sections(path);
  Section odd;
  odd.name = "zz/odd";
  odd.ndim = 1;
  odd.shape[0] = 3;
  odd.data = {1, 2, 3};
  secs.push_back(odd);
  write_sections(secs, path);
  Bytes b = slurp(path);
  b[b.size() - 1] = 0x7f;  // the last padding byte of zz/odd
  spit(path, b);
  try {
    (void)read_sections(path);
    ADD_FAILURE() << "non-zero padding was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("section 'zz/odd': padding"), std::string::npos) << e.what();
  }
}

TEST(FormatVersion2, UnsupportedVersionNamesTheRange) {
  const std::string path = temp_file("v3.bin");
  write_state(moving_state(), path);
  Bytes b = slurp(path);
  const uint32_t v = 3;
  std::memcpy(b.data() + 8, &v, 4);
  spit(path, b);
  try {
    (void)read_state(path);
    ADD_FAILURE() << "version 3 was read";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("unsupported format version 3 (this build of tillsim reads versions 1 to 2)"),
              std::string::npos)
        << e.what();
  }
}

// An unknown section with a correct table checksum was written on purpose (a newer writer's
// optional data): skipped without a word, unless its name is one edit from a known one.
TEST(FormatVersion2, UnknownSectionsAreSkippedAndNearMissesWarned) {
  const std::string path = temp_file("unknown_v2.bin");
  std::vector<Section> secs = state_to_sections(moving_state());
  Section extra;
  extra.name = "zz/future_field";
  extra.ndim = 1;
  extra.shape[0] = 8;
  extra.data.assign(8, 1);
  secs.push_back(extra);
  write_sections(secs, path);
  std::ostringstream quiet;
  EXPECT_NO_THROW((void)read_state(path, quiet));
  EXPECT_EQ(quiet.str(), "");

  extra.name = "material/mv";  // one substitution from material/mu
  secs.push_back(extra);
  write_sections(secs, path);
  std::ostringstream warn;
  EXPECT_NO_THROW((void)read_state(path, warn));
  EXPECT_EQ(warn.str(),
            path +
                ": warning: section 'material/mv' is unknown and was skipped; it is one character away from "
                "'material/mu' (a misspelt or damaged name?)\n");
}

// --------------------------------------------------------------------------------------------
// Version 1: still read

TEST(FormatVersion1, FixtureReadsAndRewritesAsVersion2) {
  const Bytes b = slurp(kV1Fixture);
  ASSERT_GE(b.size(), kFileHeaderBytes) << kV1Fixture;
  EXPECT_EQ(u32_at(b, 8), 1u);
  std::ostringstream warn;
  const State s = read_state(kV1Fixture, warn);
  EXPECT_EQ(warn.str(), "");
  EXPECT_EQ(s.name, "v1_fixture");
  ASSERT_EQ(s.grains.size(), 4u);
  EXPECT_EQ(s.grains.vx[0], Real(0.1));
  EXPECT_EQ(s.grains.vz[3], Real(0.5));
  EXPECT_EQ(s.grains.wz[3], Real(5.5));
  EXPECT_EQ(s.history.partner, (std::vector<uint32_t>{2, kWallPartnerBase}));
  EXPECT_EQ(s.params.fluid.enabled, 1);
  EXPECT_EQ(s.params.fluid.nz, 4);
  EXPECT_EQ(s.params.profile.n, 2);
  // Written before walls/top/mu existed: its stress-controlled top wall has the grains' friction.
  EXPECT_EQ(s.params.top.mode, int32_t(TopWallMode::kStress));
  EXPECT_EQ(s.params.top.own_mu, 0);
  EXPECT_EQ(make_walls(s.params).plane[kWallTop].mu, s.params.material.mu);

  const std::string v2 = temp_file("from_v1.bin");
  write_state(s, v2);
  EXPECT_EQ(u32_at(slurp(v2), 8), 2u);
  test::expect_states_equal(s, read_state(v2), "v1 -> v2", test::kAllParts);
}

// Version 1 has no table checksum, so a damaged name cannot be refused; one that is one edit
// from a known name is at least reported, by read_state and on the program's stderr.
TEST(FormatVersion1, NearMissSectionNameIsWarnedAbout) {
  Bytes b = slurp(kV1Fixture);
  replace_once(b, std::string("grains/velocity\0", 16), std::string("grains/velocitx\0", 16));
  const std::string path = temp_file("v1_near_miss.bin");
  spit(path, b);
  const std::string want = path +
                           ": warning: section 'grains/velocitx' is unknown and was skipped; it is one character "
                           "away from 'grains/velocity' (a misspelt or damaged name?)\n";
  std::ostringstream warn;
  const State s = read_state(path, warn);
  EXPECT_EQ(warn.str(), want);
  EXPECT_EQ(s.grains.vx[0], Real(0));  // the section is lost, as the warning says
  const Outcome o = run_info(path);
  EXPECT_EQ(o.code, 0) << o.err;
  EXPECT_EQ(o.err, want);
}

// Edits of one character: substitution, insertion, deletion and a swap of neighbours.
TEST(FormatVersion1, NearMissesOfEveryKind) {
  for (const char* name : {"grains/velocitx", "grains/velocityy", "grains/velocit", "grains/veloctiy", "gravitx"}) {
    std::vector<Section> secs = state_to_sections(moving_state());
    Section extra;
    extra.name = name;
    extra.ndim = 1;
    extra.shape[0] = 8;
    extra.data.assign(8, 1);
    secs.push_back(extra);
    const std::string path = temp_file("kinds.bin");
    write_sections(secs, path);
    std::ostringstream warn;
    (void)read_state(path, warn);
    EXPECT_NE(warn.str().find(std::string("section '") + name + "' is unknown"), std::string::npos) << name;
  }
}

}  // namespace
}  // namespace tillsim
