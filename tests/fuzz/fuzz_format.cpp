// libFuzzer harness of the file reader and the `tillsim info` path: any byte string must either
// read (and print) or be refused with an InputError; a crash, a sanitizer report, a hang or any
// other exception is a bug. Build: the asan preset (clang); run: ctest -R fuzz_format_bounded,
// or build-asan/tests/fuzz/fuzz_format tests/fuzz/corpus. A crash input goes to
// tests/fuzz/regressions/ (replayed by test_fuzz_regressions in every build).
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <sstream>
#include <string>

#include "tillsim/error.h"
#include "tillsim/format.h"
#include "tillsim/info.h"

namespace {

std::string scratch_path() {
  const char* dir = access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp";
  return std::string(dir) + "/tillsim_fuzz_" + std::to_string(getpid()) + ".bin";
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string path = scratch_path();
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) return 0;
  if (size) std::fwrite(data, 1, size, f);
  std::fclose(f);
  try {
    const std::vector<tillsim::Section> sections = tillsim::read_sections(path);
    std::ostringstream warnings;  // near-miss section names: not a failure, and not worth the noise
    const tillsim::State s = tillsim::read_state(path, warnings);
    std::ostringstream out;
    tillsim::print_info(s, path, out);
    (void)sections;
  } catch (const tillsim::InputError&) {
    // refused with a message: fine
  }
  return 0;
}
