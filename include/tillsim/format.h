// The tillsim binary format, version 2 (specification: docs/format.md); version 1 is still read.
//
// A file is a small header followed by named, self-describing sections (dtype, shape, byte length,
// CRC32 of the payload). Version 2 adds a CRC32 of the section table (the file header and every
// section header) to the file header, so that a damaged name, dtype, shape or length is refused
// instead of turning a known section into an unknown one. Readers build a name -> array
// dictionary, skip sections they do not know, give missing optional sections their defaults and
// refuse files that lack a required one. Floating point is always stored as float64, whatever the
// build's Real is. The Python reader/writer (python/tillsim/format.py) is the only other place
// that knows this layout.
#pragma once
#include <cstddef>
#include <cstdint>
#include <iosfwd>
#include <string>
#include <vector>

#include "tillsim/state.h"

namespace tillsim {

constexpr char kFormatMagic[8] = {'T', 'I', 'L', 'L', 'S', 'I', 'M', '\0'};
constexpr uint32_t kFormatVersion = 2;      // the version this build writes
constexpr uint32_t kFormatMinVersion = 1;   // oldest version this build reads
constexpr size_t kFileHeaderBytes = 24;     // magic[8], u32 version, u32 n_sections, u32 table CRC, u32 0
constexpr size_t kTableCrcOffset = 16;      // of the table CRC in the file header (version 2)
constexpr size_t kSectionHeaderBytes = 96;  // see docs/format.md
constexpr size_t kSectionNameBytes = 48;    // NUL-padded ASCII, at most 47 characters
constexpr int kMaxSectionDims = 4;

// Element type codes of a section (stored as one byte). 0 is never valid.
enum class DType : uint8_t { kF64 = 1, kF32 = 2, kI32 = 3, kU32 = 4, kI64 = 5, kU64 = 6, kU8 = 7 };

// Size in bytes of one element; 0 for an unknown code.
size_t dtype_size(DType t);
// "f64", "f32", ... ; "?" for an unknown code.
const char* dtype_name(DType t);

// One section as stored: raw little-endian payload bytes, no padding.
struct Section {
  std::string name;
  DType dtype = DType::kU8;
  uint8_t ndim = 0;
  uint64_t shape[kMaxSectionDims] = {0, 0, 0, 0};
  std::vector<unsigned char> data;

  uint64_t count() const;  // number of elements (1 for a scalar)
};

// Low level: every section of a file, in file order, after checking the magic, version, the
// section table's CRC (version 2), section headers, byte lengths, truncation, payload CRCs and
// padding. Throws InputError ("FILE: ...; fix the input").
std::vector<Section> read_sections(const std::string& path);

// Low level: write sections atomically (path + ".tmp", fflush + fsync, rename). Throws RunError
// naming the path when the file cannot be written completely (full disk, no permission, ...).
void write_sections(const std::vector<Section>& sections, const std::string& path);

// Read a state and validate it (validate_state). Throws InputError. An unknown section whose name
// is one character away from a known one is skipped with a one-line warning ("FILE: warning: ...")
// on `warnings` (the first form: on stderr).
State read_state(const std::string& path);
State read_state(const std::string& path, std::ostream& warnings);

// Read a state, checking the file's structure (dtypes, shapes, counts) but not the values, so that
// a caller can change settings (e.g. t_end of a continued run) and call validate_state itself.
State read_state_unvalidated(const std::string& path);
State read_state_unvalidated(const std::string& path, std::ostream& warnings);

// The state held by sections read from path (read_sections): dtypes, shapes and counts checked as
// by read_state_unvalidated, values not. Throws InputError.
State decode_sections(const std::string& path, const std::vector<Section>& sections);
// One line on `warnings` for each unknown section one character away from a known name (the
// warning of read_state).
void warn_near_miss_sections(const std::string& path, const std::vector<Section>& sections, std::ostream& warnings);

// Write a state atomically: never a half-written file under the final name. Throws RunError.
void write_state(const State& s, const std::string& path);

// The sections of a state in canonical order, as write_state writes them.
std::vector<Section> state_to_sections(const State& s);

// A state with one grain, one history entry and every optional part (the fluid with all its
// arrays): state_to_sections of it lists every section this build writes and reads.
State state_with_every_section();

// The name in `known` that `name` differs from by one edit (a changed, added or removed character,
// or two neighbours swapped); empty when there is none or when `name` is itself in `known`.
std::string near_miss_section_name(const std::string& name, const std::vector<std::string>& known);

}  // namespace tillsim
