#include "file_pieces.h"

#include <algorithm>

#include "collective_error.h"

namespace tillsim::mpi {

namespace {

// MPI's block lengths are int: pieces are split into parts of at most 1 GiB.
constexpr size_t kMaxPart = size_t(1) << 30;

// The pieces as an MPI file type (displacements = file offsets) and memory type (absolute
// addresses, used from MPI_BOTTOM), both MPI_DATATYPE_NULL when there is nothing to move.
struct PieceTypes {
  MPI_Datatype file = MPI_DATATYPE_NULL, memory = MPI_DATATYPE_NULL;
  uint64_t bytes = 0;
  PieceTypes(const PieceTypes&) = delete;
  PieceTypes& operator=(const PieceTypes&) = delete;
  explicit PieceTypes(const std::vector<FilePiece>& pieces) {
    std::vector<int> lengths;
    std::vector<MPI_Aint> offsets, addresses;
    for (const FilePiece& p : pieces)
      for (size_t done = 0; done < p.bytes; done += kMaxPart) {
        const size_t n = std::min(kMaxPart, p.bytes - done);
        MPI_Aint address = 0;
        MPI_Get_address(static_cast<char*>(p.data) + done, &address);
        lengths.push_back(int(n));
        offsets.push_back(MPI_Aint(p.offset + done));
        addresses.push_back(address);
        bytes += n;
      }
    if (lengths.empty()) return;
    MPI_Type_create_hindexed(int(lengths.size()), lengths.data(), offsets.data(), MPI_BYTE, &file);
    MPI_Type_create_hindexed(int(lengths.size()), lengths.data(), addresses.data(), MPI_BYTE, &memory);
    MPI_Type_commit(&file);
    MPI_Type_commit(&memory);
  }
  ~PieceTypes() {
    if (file != MPI_DATATYPE_NULL) MPI_Type_free(&file);
    if (memory != MPI_DATATYPE_NULL) MPI_Type_free(&memory);
  }
};

template <class Transfer>
std::string transfer_pieces(MPI_File fh, const std::vector<FilePiece>& pieces, const char* what, Transfer io) {
  const PieceTypes t(pieces);
  // Both calls are collective: a rank whose view failed still takes part in the transfer (moving
  // nothing), so that the other ranks do not wait for it.
  const int view_rc =
      MPI_File_set_view(fh, 0, MPI_BYTE, t.file != MPI_DATATYPE_NULL ? t.file : MPI_BYTE, "native", MPI_INFO_NULL);
  const bool any = view_rc == MPI_SUCCESS && t.file != MPI_DATATYPE_NULL;
  MPI_Status status;
  const int rc = any ? io(fh, MPI_BOTTOM, 1, t.memory, &status) : io(fh, nullptr, 0, MPI_BYTE, &status);
  if (view_rc != MPI_SUCCESS) return std::string("setting the file view (") + mpi_error_text(view_rc) + ")";
  if (rc != MPI_SUCCESS) return std::string(what) + " (" + mpi_error_text(rc) + ")";
  MPI_Count moved = 0;
  MPI_Get_elements_x(&status, MPI_BYTE, &moved);
  if (uint64_t(moved) != t.bytes)
    return std::string(what) + " (" + std::to_string(moved) + " of " + std::to_string(t.bytes) + " bytes)";
  return "";
}

}  // namespace

std::string write_pieces(MPI_File fh, const std::vector<FilePiece>& pieces) {
  return transfer_pieces(fh, pieces, "MPI_File_write_at_all",
                         [](MPI_File f, void* buf, int count, MPI_Datatype type, MPI_Status* st) {
                           return MPI_File_write_at_all(f, 0, buf, count, type, st);
                         });
}

std::string read_pieces(MPI_File fh, const std::vector<FilePiece>& pieces) {
  return transfer_pieces(fh, pieces, "MPI_File_read_at_all",
                         [](MPI_File f, void* buf, int count, MPI_Datatype type, MPI_Status* st) {
                           return MPI_File_read_at_all(f, 0, buf, count, type, st);
                         });
}

}  // namespace tillsim::mpi
