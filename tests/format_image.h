// Helpers of the format tests that edit a file image (its bytes) and keep it consistent: the
// version-2 section-table checksum, computed here from the specification (docs/format.md) rather
// than by the code under test.
#pragma once
#include <zlib.h>

#include <cstdint>
#include <cstring>
#include <vector>

#include "tillsim/format.h"

namespace tillsim::test {

// CRC32 of the 24-byte file header with its checksum field (bytes 16..19) taken as zero, then of
// every 96-byte section header in file order (walked by their byte lengths; the image must hold them).
inline uint32_t table_crc(const std::vector<unsigned char>& b) {
  unsigned char hdr[kFileHeaderBytes];
  std::memcpy(hdr, b.data(), kFileHeaderBytes);
  std::memset(hdr + kTableCrcOffset, 0, 4);
  uLong c = crc32(crc32(0L, Z_NULL, 0), hdr, kFileHeaderBytes);
  uint32_t n;
  std::memcpy(&n, b.data() + 12, 4);
  size_t off = kFileHeaderBytes;
  for (uint32_t k = 0; k < n && off + kSectionHeaderBytes <= b.size(); ++k) {
    c = crc32(c, b.data() + off, uInt(kSectionHeaderBytes));
    uint64_t len;
    std::memcpy(&len, b.data() + off + 88, 8);
    off += kSectionHeaderBytes + size_t((len + 7) / 8 * 8);
  }
  return uint32_t(c);
}

// Stores the table checksum of the (edited) image, as a writer of such a file would have.
inline void seal_table(std::vector<unsigned char>& b) {
  const uint32_t c = table_crc(b);
  std::memcpy(b.data() + kTableCrcOffset, &c, 4);
}

}  // namespace tillsim::test
