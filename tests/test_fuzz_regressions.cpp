// Replays the fuzz seed corpus and every crash the fuzzer ever found (tests/fuzz/regressions/)
// through the reader and the `info` path in the ordinary build: each file reads or is refused
// with one InputError line; nothing else may happen.
#include <gtest/gtest.h>

#include <filesystem>
#include <sstream>

#include "tillsim/error.h"
#include "tillsim/format.h"
#include "tillsim/info.h"

#ifndef TILLSIM_FUZZ_DIR
#error "TILLSIM_FUZZ_DIR must be defined by the build"
#endif

namespace tillsim {
namespace {

// Replays every input of TILLSIM_FUZZ_DIR/sub; returns how many there were (-1: no such folder).
int replay(const std::string& sub, int* accepted) {
  const std::filesystem::path dir = std::filesystem::path(TILLSIM_FUZZ_DIR) / sub;
  if (!std::filesystem::is_directory(dir)) {
    ADD_FAILURE() << dir << " is not a folder";
    return -1;
  }
  int n = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    if (!e.is_regular_file() || e.path().filename().string()[0] == '.' || e.path().extension() == ".md") continue;
    const std::string p = e.path().string();
    SCOPED_TRACE(p);
    ++n;
    try {
      const State s = read_state(p);
      std::ostringstream out;
      print_info(s, p, out);
      ++*accepted;
    } catch (const InputError& err) {
      const std::string m = err.what();
      EXPECT_EQ(m.find('\n'), std::string::npos) << m;
      EXPECT_EQ(m.rfind(p, 0), 0u) << "the message names the file: " << m;
    }
  }
  return n;
}

// The committed seed corpus (tests/fuzz/make_corpus.py writes it): three valid files and eleven
// damaged variants. An empty or missing corpus fails here instead of passing with nothing replayed.
TEST(FuzzRegressions, SeedCorpus) {
  int ok = 0;
  EXPECT_GE(replay("corpus", &ok), 14) << "the seed corpus is incomplete: run tests/fuzz/make_corpus.py";
  EXPECT_EQ(ok, 3);  // valid_grains.bin, valid_fluid.bin (version 2) and valid_v1.bin (version 1)
}

// Crash inputs kept after their fix; the folder holds at least its README, so a wrong
// TILLSIM_FUZZ_DIR fails here. No input in it is fine: the fuzzer has found no crash yet.
TEST(FuzzRegressions, EveryCrashFoundStaysFixed) {
  int ok = 0;
  EXPECT_GE(replay("regressions", &ok), 0);
  EXPECT_TRUE(std::filesystem::exists(std::filesystem::path(TILLSIM_FUZZ_DIR) / "regressions" / "README.md"));
}

}  // namespace
}  // namespace tillsim
