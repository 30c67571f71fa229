// The section table of a tillsim file (docs/format.md "Byte layout"): the 24-byte file header and
// the 96-byte section headers, encoded and decoded, and the payload CRC32. Shared by the serial
// writer (write_sections) and by the collective MPI writer and reader (src/mpi/), which compute a
// section's length and CRC from pieces held by different processes, so that every writer lays out
// the same bytes.
#pragma once
#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "tillsim/format.h"

namespace tillsim {

// What a section header says about its payload, without the payload.
struct SectionHeader {
  std::string name;
  DType dtype = DType::kU8;
  uint8_t ndim = 0;
  uint64_t shape[kMaxSectionDims] = {0, 0, 0, 0};
  uint64_t bytes = 0;  // payload length
  uint32_t crc = 0;    // CRC32 of the payload (0 for an empty one)
};

// A section header and where its payload starts in the file (bytes from the file's start).
struct SectionExtent {
  SectionHeader header;
  uint64_t payload_offset = 0;
};

// zlib's CRC32 of n bytes, continuing from crc (start: 0).
uint32_t payload_crc(const void* data, size_t n, uint32_t crc = 0);
// The CRC32 of the bytes A then B, from crc(A), crc(B) and B's length (zlib's crc32_combine).
uint32_t crc_concat(uint32_t crc_a, uint32_t crc_b, uint64_t bytes_b);

// Zero bytes after a payload of this length, to the next multiple of 8.
constexpr uint64_t section_padding(uint64_t bytes) { return (8 - bytes % 8) % 8; }

// The header write_sections gives a section (its CRC computed here).
SectionHeader header_of(const Section& s);

// The 96 bytes of a section header.
std::array<unsigned char, kSectionHeaderBytes> encode_section_header(const SectionHeader& h);
// A section header's fields, unchecked: for headers that read_section_table has checked.
SectionHeader decode_section_header(const unsigned char* bytes);

// The 24-byte header of a version-2 file of these sections, its section-table CRC included.
std::array<unsigned char, kFileHeaderBytes> encode_file_header(const std::vector<SectionHeader>& table);
// The CRC32 of a file header with its table-CRC field taken as zero: where the table CRC starts.
uint32_t table_crc_start(const unsigned char* file_header);

// Where each section's payload lies when the sections follow the file header back to back.
std::vector<SectionExtent> lay_out_sections(const std::vector<SectionHeader>& table);
// The length in bytes of a file of these sections.
uint64_t file_bytes(const std::vector<SectionExtent>& extents);

// Little-endian integers in a byte buffer.
inline void put_le32(unsigned char* p, uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = (unsigned char)(v >> (8 * i));
}
inline void put_le64(unsigned char* p, uint64_t v) {
  for (int i = 0; i < 8; ++i) p[i] = (unsigned char)(v >> (8 * i));
}
inline uint32_t get_le32(const unsigned char* p) {
  uint32_t v = 0;
  for (int i = 0; i < 4; ++i) v |= uint32_t(p[i]) << (8 * i);
  return v;
}
inline uint64_t get_le64(const unsigned char* p) {
  uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v |= uint64_t(p[i]) << (8 * i);
  return v;
}

}  // namespace tillsim
