// Ways a file write fails, for the tests of every atomic writer: a missing folder, a folder path
// through a regular file, a read-only folder (written by an unprivileged user: root ignores
// permissions), a target that is a folder (the final rename fails) and a file-size limit (as a
// full disk: the write fails part-way). Each case runs the writer in a child process (the
// permission drop and the limit must not reach the test process) and checks what a failed write
// must leave: a RunError of one line naming the file, no temporary file PATH.tmp, and an older
// file under PATH unchanged.
#pragma once
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>
#include <vector>

#include "tillsim/error.h"

namespace tillsim::test {

enum class WriteFailure { kMissingFolder, kParentIsAFile, kReadOnlyFolder, kTargetIsAFolder, kFileSizeLimit };

inline const char* write_failure_name(WriteFailure f) {
  switch (f) {
    case WriteFailure::kMissingFolder:
      return "missing folder";
    case WriteFailure::kParentIsAFile:
      return "parent is a file";
    case WriteFailure::kReadOnlyFolder:
      return "read-only folder";
    case WriteFailure::kTargetIsAFolder:
      return "target is a folder";
    case WriteFailure::kFileSizeLimit:
      return "file-size limit";
  }
  return "?";
}

inline const std::vector<WriteFailure>& all_write_failures() {
  static const std::vector<WriteFailure> all = {WriteFailure::kMissingFolder, WriteFailure::kParentIsAFile,
                                                WriteFailure::kReadOnlyFolder, WriteFailure::kTargetIsAFolder,
                                                WriteFailure::kFileSizeLimit};
  return all;
}

inline std::string file_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream t;
  t << in.rdbuf();
  return t.str();
}

// A writer under test: writes its file into folder `dir` and returns the file's path (known
// before writing: `path_in(dir)`).
struct AtomicWriter {
  std::function<std::string(const std::string& dir)> path_in;
  std::function<void(const std::string& dir)> write;
};

// Runs `w` into a folder under `base` prepared for failure `f`; "" when the failure was clean, else
// what was wrong. Bytes of the file-size limit: `fsize_limit` (below the size of the writer's file).
inline std::string check_write_failure(const AtomicWriter& w, WriteFailure f, const std::filesystem::path& base,
                                       size_t fsize_limit = 16) {
  namespace fs = std::filesystem;
  const fs::path root = base / (std::string("case") + std::to_string(int(f)));
  fs::remove_all(root);
  fs::create_directories(root);
  std::string dir = (root / "out").string();
  bool old_file = false;  // an earlier, complete file under the final name
  switch (f) {
    case WriteFailure::kMissingFolder:
      dir = (root / "missing" / "sub").string();
      break;
    case WriteFailure::kParentIsAFile:
      std::ofstream(root / "afile") << "x";
      dir = (root / "afile").string();
      break;
    case WriteFailure::kReadOnlyFolder:
    case WriteFailure::kFileSizeLimit:
      fs::create_directories(dir);
      w.write(dir);
      old_file = true;
      if (f == WriteFailure::kReadOnlyFolder)
        fs::permissions(dir, fs::perms::owner_read | fs::perms::owner_exec | fs::perms::group_read |
                                 fs::perms::group_exec | fs::perms::others_read | fs::perms::others_exec);
      break;
    case WriteFailure::kTargetIsAFolder:
      fs::create_directories(fs::path(w.path_in(dir)) / "keep");  // not empty: no rename replaces it
      break;
  }
  const std::string path = w.path_in(dir);
  const std::string before = old_file ? file_text(path) : "";
  std::fflush(nullptr);
  const pid_t pid = fork();
  if (pid < 0) return "fork failed";
  if (pid == 0) {
    if (f == WriteFailure::kReadOnlyFolder) {
      if (setgid(65534) != 0 || setuid(65534) != 0) _exit(20);  // nobody: permissions apply
    }
    if (f == WriteFailure::kFileSizeLimit) {
      std::signal(SIGXFSZ, SIG_IGN);  // the write fails with EFBIG instead of killing the process
      struct rlimit rl;
      getrlimit(RLIMIT_FSIZE, &rl);
      rl.rlim_cur = rlim_t(fsize_limit);
      setrlimit(RLIMIT_FSIZE, &rl);
    }
    int code = 10;
    try {
      w.write(dir);
      code = 11;
    } catch (const RunError& e) {
      const std::string msg = e.what();
      code = msg.find(path) == std::string::npos ? 12 : msg.find('\n') != std::string::npos ? 13 : 0;
      if (code) std::fprintf(stderr, "message: %s\n", msg.c_str());
    } catch (const std::exception& e) {
      std::fprintf(stderr, "not a RunError: %s\n", e.what());
      code = 14;
    }
    _exit(code);
  }
  int status = 0;
  if (waitpid(pid, &status, 0) != pid || !WIFEXITED(status)) return "the writer's process crashed";
  fs::permissions(root, fs::perms::all, fs::perm_options::add);
  if (fs::exists(dir)) fs::permissions(dir, fs::perms::owner_all, fs::perm_options::add);
  std::string why;
  switch (WEXITSTATUS(status)) {
    case 0:
      break;
    case 11:
      why = "the write succeeded; ";
      break;
    case 12:
      why = "the message does not name " + path + "; ";
      break;
    case 13:
      why = "the message has more than one line; ";
      break;
    case 14:
      why = "not a RunError; ";
      break;
    case 20:
      why = "could not drop privileges; ";
      break;
    default:
      why = "exit " + std::to_string(WEXITSTATUS(status)) + "; ";
  }
  std::error_code ec;
  if (fs::exists(path + ".tmp", ec)) why += "the temporary file " + path + ".tmp is left; ";
  if (old_file && file_text(path) != before) why += "the older file was changed; ";
  return why;
}

}  // namespace tillsim::test
