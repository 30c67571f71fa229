#include "tillsim/run/watchdog_guard.h"

#include <filesystem>
#include <utility>

#include "tillsim/error.h"
#include "tillsim/format.h"

namespace tillsim {

WatchdogGuard::WatchdogGuard(Backend& backend, const std::string& output_dir, const std::string& name,
                             std::string input)
    : backend_(backend),
      crash_path_((std::filesystem::path(output_dir) / (name + ".crash.bin")).string()),
      input_(std::move(input)) {}

void WatchdogGuard::check(const State& s, const std::string& last_file, const char* failed_step) const {
  const WatchdogReport wr = backend_.check(s.params, limits_);
  if (wr.ok()) return;
  std::string msg = watchdog_message(wr, s.params);
  if (failed_step) msg += std::string(" (the step failed with: ") + failed_step + ")";
  try {
    State bad = s;
    backend_.download(bad);
    bad.fluid.grain_load.clear();  // derived from the last good snapshot: not this state's
    write_state(bad, crash_path_);
    msg += "; the diverged state is in " + crash_path_;
  } catch (const std::exception& e) {
    msg += std::string("; (the diverged state could not be written: ") + e.what() + ")";
  }
  msg += "; the last good snapshot is " + (last_file.empty() ? input_ : last_file);
  throw RunError(msg);
}

}  // namespace tillsim
