// The one atomic-file writer (tillsim/atomic_file.h) and the writers of the model and the run that
// go through it: a failed write is one line naming the file, leaves no temporary file, and leaves
// an older file unchanged. (The VTK and .pvd writers: tests/test_vtk.cpp.)
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "test_support.h"
#include "tillsim/atomic_file.h"
#include "tillsim/format.h"
#include "tillsim/run/run_log.h"
#include "tillsim/run/status_file.h"
#include "write_failures.h"

namespace tillsim {
namespace {

namespace fs = std::filesystem;
using test::AtomicWriter;
using test::WriteFailure;

void expect_clean_failures(const AtomicWriter& w, const std::string& tag, const std::vector<WriteFailure>& cases,
                           size_t fsize_limit = 16) {
  const fs::path base = test::fresh_dir(tag);
  for (WriteFailure f : cases)
    EXPECT_EQ(test::check_write_failure(w, f, base, fsize_limit), "") << tag << ": " << test::write_failure_name(f);
  fs::remove_all(base);
}

TEST(AtomicFile, WritesAndReplacesAWholeFile) {
  const fs::path dir = test::fresh_dir("atomic_ok");
  const std::string path = (dir / "a.txt").string();
  write_file_atomically(path, "first");
  EXPECT_EQ(test::file_text(path), "first");
  write_file_atomically(path, std::string(100000, 'x'));
  EXPECT_EQ(test::file_text(path), std::string(100000, 'x'));
  EXPECT_FALSE(fs::exists(path + ".tmp"));
  {
    AtomicFile f(path);
    f.write("in ", 3);
    f.write("parts", 5);
    EXPECT_EQ(test::file_text(path), std::string(100000, 'x'));  // nothing visible before commit
    f.commit();
  }
  EXPECT_EQ(test::file_text(path), "in parts");
  {
    AtomicFile abandoned(path);
    abandoned.write("lost", 4);
  }  // never committed: the old file stays, the temporary file goes
  EXPECT_EQ(test::file_text(path), "in parts");
  EXPECT_FALSE(fs::exists(path + ".tmp"));
  fs::remove_all(dir);
}

TEST(AtomicFile, FailuresAreOneLineNamingTheFileAndLeaveNothingBehind) {
  const AtomicWriter w{[](const std::string& dir) { return dir + "/f.txt"; },
                       [](const std::string& dir) { write_file_atomically(dir + "/f.txt", std::string(4096, 'a')); }};
  expect_clean_failures(w, "atomic_fail", test::all_write_failures());
}

TEST(AtomicFile, TheMessageSaysWhatFailedAndThatTheOldFileIsKept) {
  try {
    write_file_atomically("/nonexistent-dir-tillsim/x.txt", "x");
    ADD_FAILURE() << "no error";
  } catch (const RunError& e) {
    const std::string msg = e.what();
    EXPECT_EQ(msg.rfind("/nonexistent-dir-tillsim/x.txt: cannot write: ", 0), 0u) << msg;
    EXPECT_NE(msg.find("No such file or directory"), std::string::npos) << msg;
  }
}

TEST(AtomicFile, SnapshotWritesFailCleanly) {
  State s = test::empty_state({0, 0, 0}, test::v3(1, 1, 1), true);
  s.grains.resize(3000);  // ~0.7 MB: beyond the file-size limit below
  s.history.clear_for(3000);
  const AtomicWriter w{[](const std::string& dir) { return dir + "/s.bin"; },
                       [s](const std::string& dir) { write_state(s, dir + "/s.bin"); }};
  expect_clean_failures(w, "atomic_snapshot", test::all_write_failures(), 64 * 1024);
}

TEST(AtomicFile, StatusWritesFailCleanly) {
  State s = test::empty_state({0, 0, 0}, test::v3(1, 1, 1), true);
  const AtomicWriter w{[](const std::string& dir) { return dir + "/x.status"; },
                       [s](const std::string& dir) { StatusFile(dir, "x", "cpu").write(s, "x.bin", "running"); }};
  // (Not the file-size limit: on a write that fails part-way the status file is written over in
  // place, so that a full disk still records the final state; tests/test_run_safety.cpp.)
  expect_clean_failures(w, "atomic_status",
                        {WriteFailure::kMissingFolder, WriteFailure::kParentIsAFile, WriteFailure::kReadOnlyFolder,
                         WriteFailure::kTargetIsAFolder});
}

TEST(AtomicFile, TheRunLogsRewriteOnContinuingFailsCleanly) {
  // A continued run keeps the rows before its step: the log is rewritten through a temporary file.
  State s = test::empty_state({0, 0, 0}, test::v3(1, 1, 1), true);
  s.name = "x";
  s.time.step = 50;
  s.time.file_index = 3;
  const AtomicWriter w{[](const std::string& dir) { return run_log_path(dir, "x"); },
                       [s](const std::string& dir) {
                         const std::string path = run_log_path(dir, "x");
                         if (!fs::exists(path)) {
                           std::ofstream out(path);
                           out << run_log_header() << "\n";
                           for (int k = 0; k < 100; ++k) out << k << "\t1\t2\t3\n";
                         }
                         RunLog log(dir, s, 10);
                       }};
  expect_clean_failures(w, "atomic_runlog", {WriteFailure::kReadOnlyFolder, WriteFailure::kFileSizeLimit}, 64);
}

}  // namespace
}  // namespace tillsim
