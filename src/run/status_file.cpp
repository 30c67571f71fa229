#include "tillsim/run/status_file.h"

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <utility>

#include "tillsim/error.h"

namespace tillsim {

StatusFile::StatusFile(const std::string& output_dir, const std::string& name, std::string backend)
    : path_((std::filesystem::path(output_dir) / (name + ".status")).string()), backend_(std::move(backend)) {}

void StatusFile::write(const State& s, const std::string& last_file, const std::string& state) const {
  const std::string tmp = path_ + ".tmp";
  {
    std::ofstream f(tmp);
    const double pct = s.time.t_end > 0 ? 100.0 * double(s.time.t) / double(s.time.t_end) : 100.0;
    f << std::setprecision(10) << "time " << s.time.t << "\nt_end " << s.time.t_end << "\npercent " << pct << "\nstep "
      << s.time.step << "\nlast_file " << last_file << "\nstate " << state << "\nbackend " << backend_ << "\n";
    f.close();  // flushes: a full disk shows here
    if (!f) {
      std::remove(tmp.c_str());
      throw RunError("cannot write status file " + tmp + " (disk full or not writable?)");
    }
  }
  std::filesystem::rename(tmp, path_);
}

}  // namespace tillsim
