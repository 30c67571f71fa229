// read_snapshot_block: rank 0 validates the whole file (read_state's checks) and sends its section
// table to every rank; each rank reads its id block of the split sections and the whole shared
// ones in two collective reads (its history offsets first: they say which contact rows are its),
// checks their CRCs (the split sections' over the pieces of all ranks, combined in rank order) and
// decodes its block with the serial decoder.
#include <algorithm>
#include <cstdio>
#include <cstring>
#include <iostream>

#include "collective_error.h"
#include "file_pieces.h"
#include "section_split.h"
#include "tillsim/error.h"
#include "tillsim/format.h"
#include "tillsim/mpi/snapshot_io.h"
#include "tillsim/section_table.h"
#include "tillsim/validate.h"

namespace tillsim::mpi {

namespace {

[[noreturn]] void read_failed(const std::string& path, const std::string& why) {
  throw InputError(path + ": " + why + "; fix the input");
}

std::string hex32(uint32_t v) {
  char b[16];
  std::snprintf(b, sizeof b, "0x%08x", v);
  return b;
}

// The whole file read and validated as read_state does; its section table.
std::vector<SectionHeader> validated_table(const std::string& path, std::ostream& warnings) {
  const std::vector<Section> secs = read_sections(path);
  warn_near_miss_sections(path, secs, warnings);
  validate_state(decode_sections(path, secs), path);
  std::vector<SectionHeader> table;
  for (const Section& s : secs) table.push_back(header_of(s));
  return table;
}

// Rank 0's table on every rank.
std::vector<SectionHeader> broadcast_table(MPI_Comm comm, const std::vector<SectionHeader>& table) {
  std::vector<unsigned char> bytes;
  for (const SectionHeader& h : table) {
    const auto b = encode_section_header(h);
    bytes.insert(bytes.end(), b.begin(), b.end());
  }
  uint64_t n = bytes.size();
  MPI_Bcast(&n, 1, MPI_UINT64_T, 0, comm);
  bytes.resize(size_t(n));
  MPI_Bcast(bytes.data(), int(n), MPI_BYTE, 0, comm);
  std::vector<SectionHeader> out;
  for (size_t k = 0; k + kSectionHeaderBytes <= bytes.size(); k += kSectionHeaderBytes)
    out.push_back(decode_section_header(bytes.data() + k));
  return out;
}

// A section of this rank's block: the header's dtype and shape with `rows` rows.
Section block_section(const SectionHeader& h, uint64_t rows) {
  Section s;
  s.name = h.name, s.dtype = h.dtype, s.ndim = h.ndim;
  std::copy(std::begin(h.shape), std::end(h.shape), std::begin(s.shape));
  s.shape[0] = rows;
  s.data.resize(size_t(rows * row_bytes(h)));
  return s;
}

// What this rank reads of one section: its block's rows, or the whole of a shared section.
struct ReadPart {
  const SectionExtent* extent = nullptr;
  SectionSplit split = SectionSplit::kShared;
  Section section;
  uint64_t crc_skip = 0;  // leading bytes of section.data not part of this rank's CRC piece
};

// What this rank reads: the rows of its block of each split section, each shared section whole.
std::vector<ReadPart> plan_block(const std::string& path, const std::vector<SectionExtent>& ext, IdBlock b,
                                 const uint64_t* offsets, int rank, std::vector<FilePiece>& pieces) {
  std::vector<ReadPart> parts;
  for (const SectionExtent& e : ext) {
    if (!known_section(e.header.name)) continue;  // skipped by the decoder; rank 0 checked its CRC
    ReadPart p;
    p.extent = &e;
    p.split = split_of(e.header.name);
    uint64_t first_row = 0, rows = e.header.shape[0];
    if (p.split == SectionSplit::kGrainRows) first_row = b.first, rows = b.count;
    if (p.split == SectionSplit::kOffsetRows) first_row = b.first, rows = b.count + 1, p.crc_skip = rank ? 8 : 0;
    if (p.split == SectionSplit::kContactRows) first_row = offsets[0], rows = offsets[b.count] - offsets[0];
    if (first_row + rows > e.header.shape[0] && p.split != SectionSplit::kShared)
      read_failed(path, "section '" + e.header.name +
                            "': the history offsets point past its end (the file changed "
                            "while it was read)");
    p.section = block_section(e.header, rows);
    if (p.split == SectionSplit::kShared) p.section.data.resize(size_t(e.header.bytes));  // (scalars: no rows)
    const uint64_t at = e.payload_offset + (p.split == SectionSplit::kShared ? 0 : first_row * row_bytes(e.header));
    parts.push_back(std::move(p));
    pieces.push_back({at, parts.back().section.data.data(), parts.back().section.data.size()});
  }
  return parts;
}

// The shared sections' CRCs on this rank, the split ones over every rank's piece.
void check_crcs(MPI_Comm comm, const std::string& path, const std::vector<ReadPart>& parts) {
  int rank = 0, size = 1;
  MPI_Comm_rank(comm, &rank);
  MPI_Comm_size(comm, &size);
  std::vector<uint64_t> mine(2 * parts.size(), 0), all(mine.size() * size_t(size), 0);
  for (size_t k = 0; k < parts.size(); ++k) {
    const std::vector<unsigned char>& d = parts[k].section.data;
    const uint64_t skip = std::min<uint64_t>(parts[k].crc_skip, d.size());
    mine[2 * k] = d.size() - skip;
    mine[2 * k + 1] = payload_crc(d.data() + skip, size_t(d.size() - skip));
  }
  MPI_Allgather(mine.data(), int(mine.size()), MPI_UINT64_T, all.data(), int(mine.size()), MPI_UINT64_T, comm);
  on_every_rank(comm, [&] {
    for (size_t k = 0; k < parts.size(); ++k) {
      const SectionHeader& h = parts[k].extent->header;
      uint32_t crc = uint32_t(mine[2 * k + 1]);
      if (parts[k].split != SectionSplit::kShared) {
        crc = 0;
        for (int r = 0; r < size; ++r)
          crc = crc_concat(crc, uint32_t(all[2 * (size_t(r) * parts.size() + k) + 1]),
                           all[2 * (size_t(r) * parts.size() + k)]);
      }
      if (crc != h.crc)
        read_failed(path, "section '" + h.name + "': checksum mismatch of the parts the ranks read (stored CRC32 " +
                              hex32(h.crc) + ", computed " + hex32(crc) + "): the file changed while it was read");
    }
  });
}

const SectionExtent* find(const std::vector<SectionExtent>& ext, const char* name) {
  for (const SectionExtent& e : ext)
    if (e.header.name == name) return &e;
  return nullptr;
}

}  // namespace

SnapshotBlock read_snapshot_block(MPI_Comm comm, const std::string& path) {
  return read_snapshot_block(comm, path, std::cerr);
}

SnapshotBlock read_snapshot_block(MPI_Comm comm, const std::string& path, std::ostream& warnings) {
  int rank = 0, size = 1;
  MPI_Comm_rank(comm, &rank);
  MPI_Comm_size(comm, &size);
  std::vector<SectionHeader> table;
  on_every_rank(comm, [&] {
    if (rank == 0) table = validated_table(path, warnings);
  });
  const std::vector<SectionExtent> ext = lay_out_sections(broadcast_table(comm, table));
  const SectionExtent* gx = find(ext, "grains/x");  // present: rank 0 validated the file
  SnapshotBlock out;
  out.n_total = gx ? gx->header.shape[0] : 0;
  const IdBlock b = id_block(out.n_total, rank, size);
  out.first = b.first;

  MPI_File fh = MPI_FILE_NULL;
  const int open_rc = MPI_File_open(comm, path.c_str(), MPI_MODE_RDONLY, MPI_INFO_NULL, &fh);
  on_every_rank(comm, [&] {
    if (open_rc != MPI_SUCCESS) read_failed(path, "cannot open the file (" + mpi_error_text(open_rc) + ")");
  });
  std::vector<ReadPart> parts;
  try {
    // The block's history offsets [first, first + count]: where its contact rows lie.
    std::vector<uint64_t> offsets(size_t(b.count) + 1, 0);
    std::vector<FilePiece> pieces;
    if (const SectionExtent* so = find(ext, "history/offset"))
      pieces.push_back({so->payload_offset + 8 * b.first, offsets.data(), 8 * offsets.size()});
    std::string error = read_pieces(fh, pieces);
    on_every_rank(comm, [&] {
      if (!error.empty()) read_failed(path, "section 'history/offset': " + error);
    });
    pieces.clear();
    on_every_rank(comm, [&] {
      if (offsets[b.count] < offsets[0])
        read_failed(path, "section 'history/offset': the file changed while it was read");
      parts = plan_block(path, ext, b, offsets.data(), rank, pieces);
    });
    error = read_pieces(fh, pieces);
    on_every_rank(comm, [&] {
      if (!error.empty())
        read_failed(path, "reading the block of grains " + std::to_string(b.first) + ".." +
                              std::to_string(b.first + b.count) + ": " + error);
    });
    check_crcs(comm, path, parts);
  } catch (...) {
    MPI_File_close(&fh);
    throw;
  }
  MPI_File_close(&fh);
  on_every_rank(comm, [&] {
    std::vector<Section> secs;
    for (ReadPart& p : parts) {
      if (p.split == SectionSplit::kOffsetRows) {  // the block's offsets from 0
        std::vector<uint64_t> o(size_t(p.section.count()));
        std::memcpy(o.data(), p.section.data.data(), p.section.data.size());
        const uint64_t base = o.front();
        for (uint64_t& v : o) v -= base;
        std::memcpy(p.section.data.data(), o.data(), p.section.data.size());
      }
      secs.push_back(std::move(p.section));
    }
    out.state = decode_sections(path, secs);
  });
  return out;
}

}  // namespace tillsim::mpi
