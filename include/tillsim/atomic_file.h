// A file replaced atomically: written to PATH.tmp, flushed to the disk (fsync), renamed over
// PATH, and the rename made durable (fsync of the folder), so that a reader, a killed run or a
// power cut finds the older file or the whole new one, never a part. Every writer of the
// program's files goes through it (snapshots, the status file, the run log's rewrite, VTK frames
// and their .pvd series).
//
// Every failure (folder missing or not writable, a folder path through a file, a full disk, the
// file-size limit, a rename refused) throws RunError of one line, "PATH: cannot write: WHAT
// failed (REASON); ...", with the temporary file removed and an older PATH unchanged.
#pragma once
#include <cstddef>
#include <string>
#include <string_view>

namespace tillsim {

class AtomicFile {
 public:
  // Creates PATH.tmp (empty).
  explicit AtomicFile(std::string path);
  // Removes PATH.tmp unless commit() succeeded.
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  // Appends n bytes.
  void write(const void* data, size_t n);
  // Flushes the file to the disk, closes it, renames it to PATH and syncs the folder.
  void commit();
  // Throws the RunError of a failure that the caller found (`what`: the step that failed, `reason`:
  // why), after removing the temporary file.
  [[noreturn]] void fail(const std::string& what, const std::string& reason);

  // PATH.tmp: for writers that open the file by name themselves (VTK's); what they write there
  // is what commit() makes durable and renames.
  const std::string& temp_path() const { return tmp_; }
  const std::string& path() const { return path_; }

 private:
  [[noreturn]] void fail_errno(const std::string& what, int err);
  void discard();

  std::string path_, tmp_;
  int fd_ = -1;
  bool created_ = false;  // PATH.tmp is ours to remove
};

// The pieces of AtomicFile, for a writer that writes PATH.tmp through another interface (the
// collective MPI writer, src/mpi/) and has made it durable itself:
// PATH.tmp, the temporary name of PATH.
std::string atomic_temp_path(const std::string& path);
// Throws the RunError of one line naming PATH, the step that failed and why.
[[noreturn]] void throw_cannot_write(const std::string& path, const std::string& what, const std::string& reason);
// Renames tmp over PATH and syncs the folder; on failure removes tmp and throws (as above).
void rename_into_place(const std::string& tmp, const std::string& path);

// The whole of `data` as PATH, atomically.
void write_file_atomically(const std::string& path, std::string_view data);

}  // namespace tillsim
