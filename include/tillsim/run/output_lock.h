// The lock a run holds on its name in its output folder (OUTPUT_DIR/NAME.lock): two runs of one
// name in one folder would overwrite each other's snapshots and status file, or mix their
// snapshots into one series. An advisory flock(2) on the lock file, which the kernel releases
// when the process ends however it ends; the file holds the holder's pid and host, to name it.
#pragma once
#include <string>

namespace tillsim {

class OutputLock {
 public:
  // Takes the lock on NAME in output_dir (which must exist). Throws InputError naming the
  // process that holds it. A lock file left by a run that ended without removing it (killed) is
  // taken over, and note() says so; on a file system without locks (some cluster mounts) the
  // run goes on unlocked, and note() says that.
  OutputLock(const std::string& output_dir, const std::string& name);
  // Removes the lock file, then releases the lock.
  ~OutputLock();
  OutputLock(const OutputLock&) = delete;
  OutputLock& operator=(const OutputLock&) = delete;

  const std::string& path() const { return path_; }
  // A line for the user about how the lock was taken ("" when there is nothing to say).
  const std::string& note() const { return note_; }

 private:
  std::string path_;
  std::string note_;
  int fd_ = -1;
};

}  // namespace tillsim
