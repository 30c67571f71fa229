// A quiet CPU run of an in-memory state through the driver, for the suites that test the driver
// (stop criteria, watchdog): the state goes to DIR/NAME.bin, the snapshots to DIR/out.
#pragma once
#include <filesystem>
#include <string>

#include "tillsim/driver.h"
#include "tillsim/format.h"
#include "tillsim/state.h"

namespace tillsim::test {

inline RunOptions cpu_run_options(const State& s, const std::filesystem::path& dir) {
  const std::string in = (dir / (s.name + ".bin")).string();
  write_state(s, in);
  RunOptions opt;
  opt.input = in;
  opt.backend = "cpu";
  opt.output_dir = (dir / "out").string();
  opt.quiet = true;
  return opt;
}

}  // namespace tillsim::test
