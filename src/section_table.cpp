#include "tillsim/section_table.h"

#include <zlib.h>

#include <cstring>

namespace tillsim {

static_assert(sizeof(z_off_t) >= 8, "crc_concat needs zlib's 64-bit offsets");

uint32_t payload_crc(const void* data, size_t n, uint32_t crc) {
  const auto* p = static_cast<const unsigned char*>(data);
  uLong c = crc;
  while (n > 0) {  // zlib takes at most 4 GiB a call
    const uInt k = n > (size_t(1) << 30) ? uInt(1u << 30) : uInt(n);
    c = crc32(c, p, k);
    p += k;
    n -= k;
  }
  return uint32_t(c);
}

uint32_t crc_concat(uint32_t crc_a, uint32_t crc_b, uint64_t bytes_b) {
  return uint32_t(crc32_combine(crc_a, crc_b, z_off_t(bytes_b)));
}

SectionHeader header_of(const Section& s) {
  SectionHeader h;
  h.name = s.name;
  h.dtype = s.dtype;
  h.ndim = s.ndim;
  for (int d = 0; d < kMaxSectionDims; ++d) h.shape[d] = s.shape[d];
  h.bytes = s.data.size();
  h.crc = payload_crc(s.data.data(), s.data.size());
  return h;
}

std::array<unsigned char, kSectionHeaderBytes> encode_section_header(const SectionHeader& h) {
  std::array<unsigned char, kSectionHeaderBytes> b{};
  std::memcpy(b.data(), h.name.data(), h.name.size());
  b[48] = uint8_t(h.dtype);
  b[49] = h.ndim;
  put_le32(b.data() + 52, h.crc);
  for (int d = 0; d < h.ndim && d < kMaxSectionDims; ++d) put_le64(b.data() + 56 + 8 * d, h.shape[d]);
  put_le64(b.data() + 88, h.bytes);
  return b;
}

SectionHeader decode_section_header(const unsigned char* b) {
  SectionHeader h;
  h.name.assign(reinterpret_cast<const char*>(b), strnlen(reinterpret_cast<const char*>(b), kSectionNameBytes));
  h.dtype = DType(b[48]);
  h.ndim = b[49];
  h.crc = get_le32(b + 52);
  for (int d = 0; d < kMaxSectionDims; ++d) h.shape[d] = get_le64(b + 56 + 8 * d);
  h.bytes = get_le64(b + 88);
  return h;
}

uint32_t table_crc_start(const unsigned char* file_header) {
  unsigned char h[kFileHeaderBytes];
  std::memcpy(h, file_header, kFileHeaderBytes);
  put_le32(h + kTableCrcOffset, 0);
  return payload_crc(h, kFileHeaderBytes);
}

std::array<unsigned char, kFileHeaderBytes> encode_file_header(const std::vector<SectionHeader>& table) {
  std::array<unsigned char, kFileHeaderBytes> hdr{};
  std::memcpy(hdr.data(), kFormatMagic, 8);
  put_le32(hdr.data() + 8, kFormatVersion);
  put_le32(hdr.data() + 12, uint32_t(table.size()));
  uint32_t crc = table_crc_start(hdr.data());
  for (const SectionHeader& h : table) {
    const auto sh = encode_section_header(h);
    crc = payload_crc(sh.data(), sh.size(), crc);
  }
  put_le32(hdr.data() + kTableCrcOffset, crc);
  return hdr;
}

std::vector<SectionExtent> lay_out_sections(const std::vector<SectionHeader>& table) {
  std::vector<SectionExtent> out;
  out.reserve(table.size());
  uint64_t pos = kFileHeaderBytes;
  for (const SectionHeader& h : table) {
    out.push_back({h, pos + kSectionHeaderBytes});
    pos += kSectionHeaderBytes + h.bytes + section_padding(h.bytes);
  }
  return out;
}

uint64_t file_bytes(const std::vector<SectionExtent>& extents) {
  if (extents.empty()) return kFileHeaderBytes;
  const SectionHeader& last = extents.back().header;
  return extents.back().payload_offset + last.bytes + section_padding(last.bytes);
}

}  // namespace tillsim
