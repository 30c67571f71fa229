#include "tillsim/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <utility>

#include "tillsim/error.h"

namespace tillsim {

namespace {

// The folder holding path ("." for a bare name).
std::string parent_folder(const std::string& path) {
  const size_t slash = path.find_last_of('/');
  if (slash == std::string::npos) return ".";
  return slash == 0 ? "/" : path.substr(0, slash);
}

}  // namespace

std::string atomic_temp_path(const std::string& path) { return path + ".tmp"; }

void throw_cannot_write(const std::string& path, const std::string& what, const std::string& reason) {
  throw RunError(path + ": cannot write: " + what + " failed (" + reason +
                 "); no file was written under this name (an older one is unchanged)");
}

void rename_into_place(const std::string& tmp, const std::string& path) {
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    throw_cannot_write(path, "rename from " + tmp, std::strerror(err ? err : EIO));
  }
  // The rename itself is durable once the folder is synced. Its failure is not an error: the
  // file is complete under its name; only a power cut could still undo the rename.
  const int dfd = ::open(parent_folder(path).c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd >= 0) {
    (void)::fsync(dfd);
    ::close(dfd);
  }
}

AtomicFile::AtomicFile(std::string path) : path_(std::move(path)), tmp_(atomic_temp_path(path_)) {
  fd_ = ::open(tmp_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd_ < 0) fail_errno("creating " + tmp_, errno);
  created_ = true;
}

AtomicFile::~AtomicFile() { discard(); }

void AtomicFile::discard() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
  if (created_) ::unlink(tmp_.c_str());  // (unlink, not remove: never a folder of that name)
  created_ = false;
}

void AtomicFile::fail(const std::string& what, const std::string& reason) {
  discard();
  throw_cannot_write(path_, what, reason);
}

void AtomicFile::fail_errno(const std::string& what, int err) { fail(what, std::strerror(err ? err : EIO)); }

void AtomicFile::write(const void* data, size_t n) {
  const char* p = static_cast<const char*>(data);
  while (n > 0) {
    const ssize_t k = ::write(fd_, p, n);
    if (k < 0 && errno == EINTR) continue;
    if (k <= 0) fail_errno("write", k < 0 ? errno : ENOSPC);
    p += k;
    n -= size_t(k);
  }
}

void AtomicFile::commit() {
  // fsync flushes the file's data whichever descriptor wrote it (also a writer that opened
  // temp_path() itself), so that the rename never publishes a name before its bytes.
  if (::fsync(fd_) != 0) fail_errno("fsync", errno);
  const int fd = std::exchange(fd_, -1);
  if (::close(fd) != 0) fail_errno("close", errno);
  created_ = false;  // from here on rename_into_place removes it on failure
  rename_into_place(tmp_, path_);
}

void write_file_atomically(const std::string& path, std::string_view data) {
  AtomicFile f(path);
  f.write(data.data(), data.size());
  f.commit();
}

}  // namespace tillsim
