#include "tillsim/run/output_lock.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>

#include "tillsim/error.h"

namespace tillsim {

namespace {

// The lock file's first line: "PID HOST" of its holder ("" when there is none yet).
std::string read_holder(int fd) {
  char buf[256] = {};
  const ssize_t n = pread(fd, buf, sizeof buf - 1, 0);
  std::string s(buf, n > 0 ? size_t(n) : 0);
  const size_t nl = s.find('\n');
  return nl == std::string::npos ? std::string() : s.substr(0, nl);  // (a line is complete once written)
}

// "pid 123 on host h" from "123 h".
std::string describe(const std::string& holder) {
  const size_t sp = holder.find(' ');
  if (sp == std::string::npos) return "pid " + holder;
  return "pid " + holder.substr(0, sp) + " on host " + holder.substr(sp + 1);
}

std::string this_holder() {
  char host[256] = {};
  if (gethostname(host, sizeof host - 1) != 0) std::strcpy(host, "?");
  return std::to_string(long(getpid())) + " " + host + "\n";
}

// Whether fd is still the file at path: a holder that ended removed the file it had locked, so
// a lock won on that removed file locks nothing that a newcomer would see.
bool is_current(int fd, const std::string& path) {
  struct stat a {
  }, b{};
  return fstat(fd, &a) == 0 && stat(path.c_str(), &b) == 0 && a.st_dev == b.st_dev && a.st_ino == b.st_ino;
}

bool no_locks_here(int err) { return err == ENOSYS || err == ENOLCK || err == EOPNOTSUPP; }

}  // namespace

OutputLock::OutputLock(const std::string& output_dir, const std::string& name)
    : path_((std::filesystem::path(output_dir) / (name + ".lock")).string()) {
  for (int attempt = 0; attempt < 100; ++attempt) {
    const int fd = ::open(path_.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (fd < 0)
      throw RunError("cannot create the lock file " + path_ + " (" + std::strerror(errno) +
                     "): is the output folder writable?");
    if (flock(fd, LOCK_EX | LOCK_NB) != 0) {
      const int err = errno;
      if (no_locks_here(err)) {
        note_ = path_ + ": this file system has no locks (" + std::strerror(err) + "): a second run of " + name +
                " in this folder would not be stopped";
        fd_ = fd;
        break;
      }
      std::string holder;
      for (int i = 0; i < 50 && (holder = read_holder(fd)).empty(); ++i) usleep(2000);  // it writes its pid next
      ::close(fd);
      if (err != EWOULDBLOCK) throw RunError("cannot lock " + path_ + " (" + std::strerror(err) + ")");
      throw InputError(path_ + ": another run of " + name + " (" + (holder.empty() ? "pid unknown" : describe(holder)) +
                       ") is writing to this output folder: wait for it to end, or give this run another --output-dir");
    }
    if (!is_current(fd, path_)) {  // the holder removed it as we opened it: lock the new one
      ::close(fd);
      continue;
    }
    const std::string old = read_holder(fd);
    if (!old.empty())
      note_ = path_ + ": taking over the lock of " + describe(old) + ", a run of " + name +
              " that ended without releasing it (killed?)";
    const std::string me = this_holder();
    // Written over the old text, then cut to length: a reader sees one whole first line.
    if (pwrite(fd, me.data(), me.size(), 0) != ssize_t(me.size()) || ftruncate(fd, off_t(me.size())) != 0) {
      const int err = errno;
      ::close(fd);
      throw RunError("cannot write the lock file " + path_ + " (" + std::strerror(err) + "; disk full?)");
    }
    fd_ = fd;
    return;
  }
  if (fd_ < 0) throw RunError("cannot lock " + path_ + ": it keeps being replaced by other runs");
}

OutputLock::~OutputLock() {
  if (fd_ < 0) return;
  ::unlink(path_.c_str());  // while still locked: a waiter that opened it sees it is gone (is_current)
  ::close(fd_);
}

}  // namespace tillsim
