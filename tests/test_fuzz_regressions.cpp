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

int replay(const std::string& sub, int* accepted) {
  int n = 0;
  for (const auto& e : std::filesystem::directory_iterator(std::string(TILLSIM_FUZZ_DIR) + "/" + sub)) {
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

TEST(FuzzRegressions, SeedCorpus) {
  int ok = 0;
  EXPECT_GE(replay("corpus", &ok), 8);
  EXPECT_GE(ok, 2);  // the valid seeds
}

TEST(FuzzRegressions, EveryCrashFoundStaysFixed) {
  int ok = 0;
  replay("regressions", &ok);
}

}  // namespace
}  // namespace tillsim
