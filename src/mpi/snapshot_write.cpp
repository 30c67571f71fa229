// write_snapshot_collective: the grains moved to their id blocks, the table agreed, then one
// collective write of every rank's pieces into PATH.tmp, synced, and renamed by rank 0.
#include <fcntl.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <functional>

#include "collective_error.h"
#include "file_pieces.h"
#include "grain_exchange.h"
#include "shared_state.h"
#include "tillsim/atomic_file.h"
#include "tillsim/mpi/snapshot_io.h"
#include "write_table.h"

namespace tillsim::mpi {

namespace {

// The same grain count and per-grain fluid arrays on every rank.
FluidRows agree_on_counts(MPI_Comm comm, const std::string& path, const State& local, uint64_t n_total) {
  const uint64_t mine[2] = {n_total, ~n_total};
  uint64_t least[2] = {0, 0};
  MPI_Allreduce(mine, least, 2, MPI_UINT64_T, MPI_MIN, comm);
  const int has[2] = {!local.fluid.grain_fx.empty(), !local.fluid.grain_load.empty()};
  int any[2] = {0, 0};
  MPI_Allreduce(has, any, 2, MPI_INT, MPI_MAX, comm);
  on_every_rank(comm, [&] {
    if (least[0] != n_total || ~least[1] != n_total)
      throw_cannot_write(path, "collecting the snapshot's grains", "the ranks give different grain counts n_total");
  });
  return {any[0] != 0, any[1] != 0};
}

// This rank's block as sections: its history offsets made global (shifted by the contacts of
// the blocks before it), history/offset without its leading entry except on rank 0.
std::vector<Section> block_sections(MPI_Comm comm, State& block) {
  int rank = 0;
  MPI_Comm_rank(comm, &rank);
  uint64_t m = block.history.partner.size(), before = 0;
  MPI_Exscan(&m, &before, 1, MPI_UINT64_T, MPI_SUM, comm);
  if (rank == 0) before = 0;  // MPI_Exscan leaves rank 0's result undefined
  std::vector<Section> secs;
  on_every_rank(comm, [&] {
    for (uint64_t& o : block.history.offset) o += before;
    secs = state_to_sections(block);
    if (rank != 0)
      for (Section& s : secs)
        if (split_of(s.name) == SectionSplit::kOffsetRows) s.data.erase(s.data.begin(), s.data.begin() + 8);
  });
  return secs;
}

// This rank's pieces of the file: rank 0 the file header, the section headers, the shared
// payloads and the padding; every rank its pieces of the split sections.
struct FileImage {
  std::array<unsigned char, kFileHeaderBytes> file_header{};
  std::vector<std::array<unsigned char, kSectionHeaderBytes>> headers;
  std::vector<FilePiece> pieces;
  uint64_t bytes = 0;  // of the whole file
};

void lay_out(const std::vector<WritePart>& parts, bool rank0, FileImage& img) {
  static unsigned char zeros[8] = {};
  std::vector<SectionHeader> table;
  for (const WritePart& p : parts) table.push_back(p.header);
  const std::vector<SectionExtent> ext = lay_out_sections(table);
  img.bytes = file_bytes(ext);
  img.file_header = encode_file_header(table);
  if (rank0) img.pieces.push_back({0, img.file_header.data(), img.file_header.size()});
  img.headers.reserve(parts.size());
  for (size_t k = 0; k < parts.size(); ++k) {
    const WritePart& p = parts[k];
    const uint64_t at = ext[k].payload_offset;
    if (rank0) {
      img.headers.push_back(encode_section_header(p.header));
      img.pieces.push_back({at - kSectionHeaderBytes, img.headers.back().data(), kSectionHeaderBytes});
    }
    if (p.bytes > 0 && (rank0 || p.split != SectionSplit::kShared))
      img.pieces.push_back({at + p.offset, const_cast<unsigned char*>(p.data), size_t(p.bytes)});
    if (rank0 && section_padding(p.header.bytes) > 0)
      img.pieces.push_back({at + p.header.bytes, zeros, size_t(section_padding(p.header.bytes))});
  }
}

// The errno of opening and syncing `file` (0: both worked).
int fsync_errno(const std::string& file) {
  const int fd = ::open(file.c_str(), O_WRONLY | O_CLOEXEC);
  if (fd < 0) return errno;
  const int err = ::fsync(fd) == 0 ? 0 : errno;
  ::close(fd);
  return err;
}

// PATH.tmp written, synced and renamed to PATH; on failure PATH.tmp is removed on every rank's
// word and every rank throws the same RunError.
void write_image(MPI_Comm comm, const std::string& path, const FileImage& img) {
  int rank = 0;
  MPI_Comm_rank(comm, &rank);
  const std::string tmp = atomic_temp_path(path);
  MPI_File fh = MPI_FILE_NULL;
  const int open_rc = MPI_File_open(comm, tmp.c_str(), MPI_MODE_CREATE | MPI_MODE_WRONLY, MPI_INFO_NULL, &fh);
  on_every_rank(comm, [&] {
    if (open_rc != MPI_SUCCESS) throw_cannot_write(path, "creating " + tmp, mpi_error_text(open_rc));
  });
  auto check = [&](int rc, const char* what) {
    if (rc != MPI_SUCCESS) throw_cannot_write(path, what, mpi_error_text(rc));
  };
  // A failed call's reason, with the errno of the same thing done in POSIX where MPI's says none.
  auto check_why = [&](int rc, const char* what, const std::function<int()>& probe) {
    const MpiFailure why = rc == MPI_SUCCESS ? MpiFailure{} : mpi_failure(rc, probe);
    auto step = [&] {
      if (rc != MPI_SUCCESS) throw_cannot_write(path, what, why.text);
    };
    on_every_rank(comm, step, why.detail);
  };
  try {
    const int size_rc = MPI_File_set_size(fh, MPI_Offset(img.bytes));  // also drops an older PATH.tmp's tail
    check_why(size_rc, "MPI_File_set_size", [&] { return ::truncate(tmp.c_str(), off_t(img.bytes)) == 0 ? 0 : errno; });
    const std::string write_error = write_pieces(fh, img.pieces);
    on_every_rank(comm, [&] {
      if (!write_error.empty()) throw_cannot_write(path, "writing " + tmp, write_error);
    });
    const int sync_rc = MPI_File_sync(fh);
    check_why(sync_rc, "MPI_File_sync", [&] { return fsync_errno(tmp); });
  } catch (...) {
    MPI_File_close(&fh);
    if (rank == 0) ::unlink(tmp.c_str());
    throw;
  }
  const int close_rc = MPI_File_close(&fh);
  try {
    on_every_rank(comm, [&] { check(close_rc, "MPI_File_close"); });
    on_every_rank(comm, [&] {
      if (rank == 0) rename_into_place(tmp, path);
    });
  } catch (...) {
    if (rank == 0) ::unlink(tmp.c_str());
    throw;
  }
}

}  // namespace

void write_snapshot_collective(MPI_Comm comm, const std::string& path, const State& local,
                               const std::vector<uint64_t>& ids, uint64_t n_total) {
  int rank = 0;
  MPI_Comm_rank(comm, &rank);
  const FluidRows rows = agree_on_counts(comm, path, local, n_total);
  on_every_rank(comm, [&] { check_owned_grains(path, local, ids, n_total, rows); });
  State block = shared_part(local);
  gather_id_block(comm, path, local, ids, n_total, rows, block);
  const std::vector<Section> secs = block_sections(comm, block);
  const std::vector<WritePart> parts = agree_on_table(comm, path, secs, block.grains.size() == 0, n_total);
  FileImage img;
  lay_out(parts, rank == 0, img);
  write_image(comm, path, img);
}

}  // namespace tillsim::mpi
