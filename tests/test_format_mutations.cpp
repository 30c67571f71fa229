// A mutation corpus for the reader: a valid small file (the committed version-1 fixture, rewritten
// as version 2) is changed in N deterministic ways, and `tillsim info` on each must either exit 0
// with the state unchanged, or exit 2 with one line on stderr naming the file. Never a crash,
// another exit code or a silently changed state. FormatMutations.Bounded (CI, a few seconds) takes
// 1200 mutations, every kind in turn, and runs the program on the first 60 and the same calls
// (read_state, print_info) in this process on the rest; FormatMutationsSoak.Many runs the program
// on 30000 (configure with -DTILLSIM_SOAK_TESTS=ON, then ctest -L soak).
//
// Kinds: one-bit flips (every byte of the file header, every third byte of each section header,
// random bytes anywhere); truncations; header fields (version, section count, table checksum,
// reserved; with and without a recomputed table checksum); and, with every checksum recomputed
// (written by write_sections), non-finite values in each f64 section, each section removed, and
// each section retyped. A removed section takes its documented default; nothing else may change.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <limits>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "format_image.h"
#include "test_support.h"
#include "tillsim/error.h"
#include "tillsim/format.h"
#include "tillsim/info.h"

#ifndef TILLSIM_FIXTURE_DIR
#error "TILLSIM_FIXTURE_DIR (tests/fixtures) must be defined by the build"
#endif
#ifndef TILLSIM_BIN
#error "TILLSIM_BIN (path of the tillsim program) must be defined by the build"
#endif

namespace tillsim {
namespace {

using Bytes = std::vector<unsigned char>;

// Mutations expected to fail, each with its reason: cases that a value rule of validate_state
// (src/validate.cpp, being extended separately) does not catch yet. A listed case that passes is
// reported, so that its entry goes once it is fixed.
const std::map<std::string, std::string>& known_gaps() {
  static const std::map<std::string, std::string> gaps = {};  // none known
  return gaps;
}

Bytes slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return Bytes(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

// A new file each time: ext4 flushes a file that is truncated and rewritten.
void spit(const std::string& path, const Bytes& b) {
  std::filesystem::remove(path);
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(b.data()), std::streamsize(b.size()));
}

std::filesystem::path work_dir() {
  static const std::filesystem::path d = test::fresh_dir("format_mutations");
  return d;
}

// Every section of a state, as written: the "state" the file means, compared byte for byte.
std::vector<Section> meaning(const State& s) { return state_to_sections(s); }

bool same_section(const Section& a, const Section& b) {
  return a.name == b.name && a.dtype == b.dtype && a.ndim == b.ndim &&
         std::memcmp(a.shape, b.shape, sizeof a.shape) == 0 && a.data == b.data;
}

// The fluid arrays a run's snapshot holds and an input need not (porosity, dphi/dt, permeability,
// mean grain velocity, per-grain fluid force and load), filled with valid values, so that every
// section of the format is mutated.
void fill_every_fluid_array(State& s) {
  const FluidParams& f = s.params.fluid;
  FluidState& fs = s.fluid;
  const size_t nc = size_t(f.nx) * size_t(f.ny) * size_t(f.nz), n = s.grains.size();
  fs.phi.assign(nc, Real(0.5) * (f.phi_min + f.phi_max));
  fs.dphi_dt.assign(nc, Real(1e-3));
  fs.k.assign(nc, Real(1e-12));
  fs.vx.assign(nc, Real(0.01));
  fs.vy.assign(nc, Real(0));
  fs.vz.assign(nc, Real(-0.02));
  fs.grain_fx.assign(n, Real(1e-4));
  fs.grain_fy.assign(n, Real(0));
  fs.grain_fz.assign(n, Real(-2e-4));
  fs.grain_load.assign(n, Real(0.3));
}

// The mutated file as bytes, with a name; `removed` names the section left out (if any).
struct Mutation {
  std::string name;
  Bytes bytes;
  std::string removed;
};

class Corpus {
 public:
  Corpus() {
    base_state_ = read_state(std::string(TILLSIM_FIXTURE_DIR) + "/format_v1_small.bin");
    fill_every_fluid_array(base_state_);
    const std::string p = (work_dir() / "base.bin").string();
    write_state(base_state_, p);
    base_ = slurp(p);
    sections_ = read_sections(p);
    base_state_ = read_state(p);  // as read: fluid/grain_load, a derived field, is not read back
  }
  const State& state() const { return base_state_; }

  // n mutations, deterministic for a seed: every kind in turn (each kind's list shuffled), then
  // random one-bit flips once the kinds are used up.
  std::vector<Mutation> make(size_t n, uint64_t seed) const {
    std::mt19937_64 rng(seed);
    std::vector<std::vector<Mutation>> kinds(6);
    header_fields(kinds[0]);
    table_flips(kinds[1]);
    truncations(kinds[2]);
    non_finite(kinds[3]);
    removals(kinds[4]);
    retypes(kinds[5]);
    for (auto& k : kinds) std::shuffle(k.begin(), k.end(), rng);
    std::vector<Mutation> out;
    for (size_t i = 0; out.size() < n; ++i) {
      bool any = false;
      for (auto& k : kinds)
        if (i < k.size() && out.size() < n) out.push_back(std::move(k[i])), any = true;
      if (!any) break;
    }
    while (out.size() < n) {
      Bytes b = base_;
      const size_t off = size_t(rng() % b.size());
      const int bit = int(rng() % 8);
      b[off] ^= uint8_t(1u << bit);
      out.push_back({"flip:" + std::to_string(off) + ":" + std::to_string(bit), std::move(b), ""});
    }
    return out;
  }

 private:
  void header_fields(std::vector<Mutation>& out) const {
    auto with_u32 = [&](const std::string& name, size_t off, uint32_t v, bool reseal) {
      Bytes b = base_;
      std::memcpy(b.data() + off, &v, 4);
      if (reseal) test::seal_table(b);
      out.push_back({name, std::move(b), ""});
    };
    uint32_t n;
    std::memcpy(&n, base_.data() + 12, 4);
    for (uint32_t v : {0u, 1u, 3u, 0xFFFFFFFFu}) with_u32("version:" + std::to_string(v), 8, v, false);
    for (uint32_t v : {0u, n - 1, n + 1, 0xFFFFFFFFu})
      for (bool reseal : {false, true})
        with_u32("n_sections:" + std::to_string(v) + (reseal ? ":sealed" : ""), 12, v, reseal);
    with_u32("table_crc:0", 16, 0, false);
    with_u32("reserved:1", 20, 1, false);
    with_u32("reserved:1:sealed", 20, 1, true);
  }

  // One bit of every byte of the file header and of every section header.
  void table_flips(std::vector<Mutation>& out) const {
    size_t off = 0;
    auto flip = [&](size_t at) {
      Bytes b = base_;
      b[at] ^= uint8_t(1u << (at % 8));
      out.push_back({"table_flip:" + std::to_string(at), std::move(b), ""});
    };
    for (; off < kFileHeaderBytes; ++off) flip(off);
    for (const Section& s : sections_) {
      for (size_t i = 0; i < kSectionHeaderBytes; i += 3) flip(off + i);  // every third byte of each
      off += kSectionHeaderBytes + (s.data.size() + 7) / 8 * 8;
    }
  }

  void truncations(std::vector<Mutation>& out) const {
    size_t off = kFileHeaderBytes;
    for (const Section& s : sections_) {
      for (size_t cut : {off, off + 50, off + kSectionHeaderBytes + 1})
        if (cut < base_.size())
          out.push_back({"truncate:" + std::to_string(cut), Bytes(base_.begin(), base_.begin() + long(cut)), ""});
      off += kSectionHeaderBytes + (s.data.size() + 7) / 8 * 8;
    }
    for (size_t cut : {size_t(0), size_t(7), size_t(23), base_.size() - 1})
      out.push_back({"truncate:" + std::to_string(cut), Bytes(base_.begin(), base_.begin() + long(cut)), ""});
  }

  Mutation written(const std::string& name, const std::vector<Section>& secs, const std::string& removed = "") const {
    const std::string p = (work_dir() / "written.bin").string();
    std::filesystem::remove(p);
    write_sections(secs, p);
    return {name, slurp(p), removed};
  }

  void non_finite(std::vector<Mutation>& out) const {
    const double values[] = {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
                             -std::numeric_limits<double>::infinity()};
    const char* names[] = {"nan", "inf", "-inf"};
    for (size_t k = 0; k < sections_.size(); ++k) {
      if (sections_[k].dtype != DType::kF64 || sections_[k].data.empty()) continue;
      for (int v = 0; v < 3; ++v) {
        std::vector<Section> secs = sections_;
        Section& s = secs[k];
        const size_t at = (s.data.size() / 8 - 1) * 8;  // the last entry
        std::memcpy(s.data.data() + at, &values[v], 8);
        out.push_back(written("nonfinite:" + s.name + ":" + names[v], secs));
      }
    }
  }

  void removals(std::vector<Mutation>& out) const {
    for (size_t k = 0; k < sections_.size(); ++k) {
      std::vector<Section> secs = sections_;
      secs.erase(secs.begin() + long(k));
      out.push_back(written("remove:" + sections_[k].name, secs, sections_[k].name));
    }
  }

  // Another dtype of the same element size (the payload reinterpreted), and one of another size.
  void retypes(std::vector<Mutation>& out) const {
    for (size_t k = 0; k < sections_.size(); ++k) {
      std::vector<Section> secs = sections_;
      Section& s = secs[k];
      const size_t isz = dtype_size(s.dtype);
      if (isz == 8)
        s.dtype = s.dtype == DType::kF64 ? DType::kI64 : DType::kF64;
      else if (isz == 4)
        s.dtype = s.dtype == DType::kI32 ? DType::kU32 : DType::kI32;
      else if (s.ndim == 1) {
        s.dtype = DType::kI32;
        s.data.resize(s.data.size() * 4);
      }
      out.push_back(written("retype:" + s.name, secs));
    }
  }

  State base_state_;
  Bytes base_;
  std::vector<Section> sections_;
};

struct Outcome {
  int code = -1;
  std::string err;
};

Outcome run_info(const std::string& file) {
  const std::string err = file + ".stderr";
  const std::string cmd = std::string("'") + TILLSIM_BIN + "' info '" + file + "' >/dev/null 2>'" + err + "'";
  const int st = std::system(cmd.c_str());
  Outcome o;
  o.code = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + (WIFSIGNALED(st) ? WTERMSIG(st) : 0);
  std::ifstream f(err);
  std::stringstream b;
  b << f.rdbuf();
  o.err = b.str();
  return o;
}

// The outcome of `tillsim info FILE`, or of the same in this process (read_state, print_info):
// exit 2 for an InputError, 0 for a file read.
Outcome info_in_process(const std::string& file) {
  Outcome o;
  try {
    std::ostringstream warnings, out;
    print_info(read_state(file, warnings), file, out);
    o.code = 0;
    o.err = warnings.str();
  } catch (const InputError& e) {
    o.code = 2;
    o.err = std::string(e.what()) + "\n";
  } catch (const std::exception& e) {
    o.code = 1;
    o.err = std::string("an exception other than InputError: ") + e.what();
  }
  return o;
}

struct Tally {
  size_t refused = 0, unchanged = 0;
};

// What is wrong with the outcome of one mutation; empty when it is one of the two allowed ones.
std::string check_one(const Corpus& c, const Mutation& m, const std::string& file, bool program, Tally& t) {
  const Outcome o = program ? run_info(file) : info_in_process(file);
  if (o.code == 2) {
    const bool one_line = !o.err.empty() && o.err.find('\n') == o.err.size() - 1;
    if (!one_line || o.err.find(file + ": ") == std::string::npos)
      return "exit 2 without one line naming the file: " + o.err;
    ++t.refused;
    return {};
  }
  if (o.code != 0) return "exit " + std::to_string(o.code) + ": " + o.err;
  ++t.unchanged;
  std::ostringstream warnings;
  const std::vector<Section> got = meaning(read_state(file, warnings));
  const std::vector<Section> want = meaning(c.state());
  std::map<std::string, const Section*> by_name;
  for (const Section& s : got) by_name[s.name] = &s;
  for (const Section& w : want) {
    if (w.name == m.removed) continue;  // it takes its documented default
    auto it = by_name.find(w.name);
    if (it == by_name.end()) return "exit 0, but section '" + w.name + "' is gone";
    if (!same_section(*it->second, w)) return "exit 0, but section '" + w.name + "' changed";
  }
  return {};
}

// Runs n mutations, the first n_program of them through the tillsim program and the others through
// the same calls in this process (a program start costs tens of milliseconds). Failures outside
// known_gaps() fail the test; a known gap that no longer fails is reported too (remove it then).
void run_corpus(size_t n, size_t n_program, uint64_t seed) {
  const Corpus c;
  const std::vector<Mutation> ms = c.make(n, seed);
  ASSERT_EQ(ms.size(), n);
  const std::string file = (work_dir() / "m.bin").string();
  size_t gaps_seen = 0;
  Tally t;
  for (size_t k = 0; k < ms.size(); ++k) {
    const Mutation& m = ms[k];
    spit(file, m.bytes);
    const std::string problem = check_one(c, m, file, k < n_program, t);
    const auto gap = known_gaps().find(m.name);
    if (gap == known_gaps().end()) {
      EXPECT_EQ(problem, "") << m.name;
    } else {
      ++gaps_seen;
      EXPECT_NE(problem, "") << m.name << " is refused now (" << gap->second
                             << " no longer holds): remove it from known_gaps()";
    }
  }
  std::cout << "[ mutations ] " << ms.size() << " files (" << std::min(n, n_program)
            << " through the program): " << t.refused << " refused, " << t.unchanged << " read unchanged, " << gaps_seen
            << " known gaps (expected to fail)\n";
}

TEST(FormatMutations, Bounded) { run_corpus(1200, 60, 1); }

TEST(FormatMutationsSoak, Many) { run_corpus(30000, 30000, 2); }

}  // namespace
}  // namespace tillsim
