#include "write_table.h"

#include <cstring>
#include <map>

#include "collective_error.h"
#include "tillsim/atomic_file.h"

namespace tillsim::mpi {

namespace {

[[noreturn]] void mismatch(const std::string& path, const std::string& why) {
  throw_cannot_write(path, "agreeing on the snapshot's sections", why);
}

// Name, dtype and shape of each section, as 96-byte headers (length and CRC left 0).
std::vector<unsigned char> encode_shapes(const std::vector<Section>& secs) {
  std::vector<unsigned char> out;
  for (const Section& s : secs) {
    SectionHeader h;
    h.name = s.name, h.dtype = s.dtype, h.ndim = s.ndim;
    std::memcpy(h.shape, s.shape, sizeof h.shape);
    const auto b = encode_section_header(h);
    out.insert(out.end(), b.begin(), b.end());
  }
  return out;
}

// The last rank's section shapes, on every rank.
std::vector<SectionHeader> reference_shapes(MPI_Comm comm, const std::vector<Section>& mine) {
  int rank = 0, size = 1;
  MPI_Comm_rank(comm, &rank);
  MPI_Comm_size(comm, &size);
  std::vector<unsigned char> bytes;
  if (rank == size - 1) bytes = encode_shapes(mine);
  uint64_t n = bytes.size();
  MPI_Bcast(&n, 1, MPI_UINT64_T, size - 1, comm);
  bytes.resize(size_t(n));
  MPI_Bcast(bytes.data(), int(n), MPI_BYTE, size - 1, comm);
  std::vector<SectionHeader> out;
  for (size_t k = 0; k + kSectionHeaderBytes <= bytes.size(); k += kSectionHeaderBytes)
    out.push_back(decode_section_header(bytes.data() + k));
  return out;
}

bool same_shape(const SectionHeader& ref, const Section& s, bool from_second_dim) {
  if (ref.dtype != s.dtype || ref.ndim != s.ndim) return false;
  for (int d = from_second_dim ? 1 : 0; d < kMaxSectionDims; ++d)
    if (ref.shape[d] != s.shape[d]) return false;
  return true;
}

// This rank's pieces in the reference order; its sections checked against the reference.
std::vector<WritePart> match_reference(const std::string& path, const std::vector<SectionHeader>& ref,
                                       const std::vector<Section>& mine, bool block_empty) {
  std::map<std::string, const Section*> by_name;
  for (const Section& s : mine) by_name[s.name] = &s;
  std::vector<WritePart> parts;
  for (const SectionHeader& h : ref) {
    WritePart p;
    p.header = h;
    p.split = split_of(h.name);
    const auto it = by_name.find(h.name);
    if (it == by_name.end()) {
      // A rank without grains has no per-grain fluid sections (an empty array is no array).
      if (p.split == SectionSplit::kShared || !block_empty)
        mismatch(path, "section '" + h.name + "' is missing on a rank that has the others");
    } else {
      const Section& s = *it->second;
      if (!same_shape(h, s, p.split != SectionSplit::kShared))
        mismatch(path, "section '" + h.name +
                           "' has another dtype or shape on some rank (the non-grain state must be "
                           "the same on every rank)");
      p.data = s.data.data();
      p.bytes = s.data.size();
      by_name.erase(it);
    }
    parts.push_back(p);
  }
  if (!by_name.empty())
    mismatch(path, "section '" + by_name.begin()->first +
                       "' is present on some ranks only (the non-grain state must "
                       "be the same on every rank)");
  return parts;
}

// Rank 0's length and CRC of every shared section, on every rank; each rank checks its own.
void agree_on_shared(MPI_Comm comm, const std::string& path, std::vector<WritePart>& parts) {
  int rank = 0;
  MPI_Comm_rank(comm, &rank);
  std::vector<uint64_t> mine(2 * parts.size(), 0), rank0;
  on_every_rank(comm, [&] {
    for (size_t k = 0; k < parts.size(); ++k)
      if (parts[k].split == SectionSplit::kShared)
        mine[2 * k] = parts[k].bytes, mine[2 * k + 1] = payload_crc(parts[k].data, size_t(parts[k].bytes));
  });
  rank0 = mine;
  MPI_Bcast(rank0.data(), int(rank0.size()), MPI_UINT64_T, 0, comm);
  on_every_rank(comm, [&] {
    for (size_t k = 0; k < parts.size(); ++k)
      if (parts[k].split == SectionSplit::kShared &&
          (mine[2 * k] != rank0[2 * k] || mine[2 * k + 1] != rank0[2 * k + 1]))
        mismatch(path, "section '" + parts[k].header.name +
                           "' differs between rank 0 and another rank (the non-grain "
                           "state must be the same on every rank)");
  });
  for (size_t k = 0; k < parts.size(); ++k)
    if (parts[k].split == SectionSplit::kShared) {
      parts[k].header.bytes = rank0[2 * k];
      parts[k].header.crc = uint32_t(rank0[2 * k + 1]);
    }
}

// Every rank's length and CRC of every split section: the sections' lengths, CRCs and shapes,
// and this rank's offsets in them.
void agree_on_split(MPI_Comm comm, const std::string& path, std::vector<WritePart>& parts, uint64_t n_total) {
  int rank = 0, size = 1;
  MPI_Comm_rank(comm, &rank);
  MPI_Comm_size(comm, &size);
  const size_t k_all = parts.size();
  std::vector<uint64_t> mine(2 * k_all, 0), all(2 * k_all * size_t(size), 0);
  for (size_t k = 0; k < k_all; ++k)
    if (parts[k].split != SectionSplit::kShared)
      mine[2 * k] = parts[k].bytes, mine[2 * k + 1] = payload_crc(parts[k].data, size_t(parts[k].bytes));
  MPI_Allgather(mine.data(), int(mine.size()), MPI_UINT64_T, all.data(), int(mine.size()), MPI_UINT64_T, comm);
  on_every_rank(comm, [&] {
    for (size_t k = 0; k < k_all; ++k) {
      WritePart& p = parts[k];
      if (p.split == SectionSplit::kShared) continue;
      uint64_t bytes = 0;
      uint32_t crc = 0;
      for (int r = 0; r < size; ++r) {
        const uint64_t len = all[2 * (size_t(r) * k_all + k)];
        if (r == rank) p.offset = bytes;
        crc = crc_concat(crc, uint32_t(all[2 * (size_t(r) * k_all + k) + 1]), len);
        bytes += len;
      }
      const uint64_t row = row_bytes(p.header);
      const uint64_t rows = row ? bytes / row : 0;
      const uint64_t want = p.split == SectionSplit::kGrainRows ? n_total : n_total + 1;
      if (row == 0 || rows * row != bytes || (p.split != SectionSplit::kContactRows && rows != want))
        mismatch(path, "internal error: section '" + p.header.name + "' has " + std::to_string(bytes) +
                           " bytes from all ranks, not whole rows for " + std::to_string(n_total) + " grains");
      p.header.shape[0] = rows;
      p.header.bytes = bytes;
      p.header.crc = crc;
    }
  });
}

}  // namespace

std::vector<WritePart> agree_on_table(MPI_Comm comm, const std::string& path, const std::vector<Section>& mine,
                                      bool block_empty, uint64_t n_total) {
  const std::vector<SectionHeader> ref = reference_shapes(comm, mine);
  std::vector<WritePart> parts;
  on_every_rank(comm, [&] { parts = match_reference(path, ref, mine, block_empty); });
  agree_on_shared(comm, path, parts);
  agree_on_split(comm, path, parts, n_total);
  return parts;
}

}  // namespace tillsim::mpi
