#include "tillsim/run/status_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <filesystem>
#include <iomanip>
#include <sstream>
#include <utility>

#include "tillsim/atomic_file.h"
#include "tillsim/error.h"

namespace tillsim {

namespace {

// Writes all of text at offset 0 of fd; false with errno set on failure.
bool put_all(int fd, const std::string& text) {
  size_t done = 0;
  while (done < text.size()) {
    const ssize_t n = pwrite(fd, text.data() + done, text.size() - done, off_t(done));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    done += size_t(n);
  }
  return true;
}

}  // namespace

StatusFile::StatusFile(const std::string& output_dir, const std::string& name, std::string backend)
    : path_((std::filesystem::path(output_dir) / (name + ".status")).string()), backend_(std::move(backend)) {}

std::string StatusFile::text(const State& s, const std::string& last_file, const std::string& state) const {
  std::string one_line = state;  // (a reason is one line; the file is one key per line)
  for (char& c : one_line)
    if (c == '\n' || c == '\r') c = ' ';
  const double pct = s.time.t_end > 0 ? 100.0 * double(s.time.t) / double(s.time.t_end) : 100.0;
  std::ostringstream f;
  f << std::setprecision(10) << "time " << s.time.t << "\nt_end " << s.time.t_end << "\npercent " << pct << "\nstep "
    << s.time.step << "\nlast_file " << last_file << "\nstate " << one_line << "\nbackend " << backend_ << "\n";
  return f.str();
}

void StatusFile::write(const State& s, const std::string& last_file, const std::string& state) const {
  const std::string t = text(s, last_file, state);
  std::string why;
  try {
    write_file_atomically(path_, t);
    return;
  } catch (const RunError& e) {
    why = e.what();
  }
  // A full disk has no block for a new file, but the old status file has one: write over it (a
  // few hundred bytes, one block), so that the final state of a run that fails on a full disk
  // is still on record.
  const int old = ::open(path_.c_str(), O_WRONLY | O_CLOEXEC);
  if (old >= 0) {
    const bool ok = put_all(old, t) && ftruncate(old, off_t(t.size())) == 0 && fsync(old) == 0;
    ::close(old);
    if (ok) return;
  }
  throw RunError(why);
}

}  // namespace tillsim
