#include "tillsim/schema.h"

#include <string>
#include <vector>

#include "tillsim/format.h"
#include "tillsim/grain_fields.h"

namespace tillsim {
namespace {

std::string quoted(const std::string& s) {  // a JSON string (names and units are plain ASCII)
  std::string q = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') q += '\\';
    q += c;
  }
  return q + "\"";
}

const char* file_name(GrainFile f) {
  return f == GrainFile::Required ? "required" : f == GrainFile::Optional ? "optional" : "not stored";
}
const char* sort_name(GrainSort s) { return s == GrainSort::Moved ? "moved" : "stay"; }
const char* check_name(GrainCheck c) {
  return c == GrainCheck::Finite ? "finite" : c == GrainCheck::Positive ? "finite and > 0" : "none";
}

void print_grain_fields(std::ostream& out) {
  out << "  \"grain_fields\": [\n";
  for (size_t k = 0; k < kGrainFieldCount; ++k) {
    const GrainFieldInfo& f = kGrainFields[k];
    out << "    {\"member\": " << quoted(f.member) << ", \"view\": " << quoted(f.view)
        << ", \"dtype\": " << quoted(f.dtype) << ", \"unit\": " << quoted(f.unit)
        << ", \"section\": " << quoted(f.section) << ", \"component\": " << f.comp
        << ", \"file\": " << quoted(file_name(f.file)) << ", \"sort\": " << quoted(sort_name(f.sort))
        << ", \"check\": " << quoted(check_name(f.check)) << ", \"quantity\": " << quoted(f.quantity) << "}"
        << (k + 1 < kGrainFieldCount ? "," : "") << "\n";
  }
  out << "  ],\n";
}

// One entry per grain section: shape ["N"] or ["N", components], its components' members.
void print_grain_sections(std::ostream& out) {
  out << "  \"grain_sections\": [";
  const char* sep = "\n";
  for (size_t k = 0; k < kGrainFieldCount; ++k) {
    const GrainFieldInfo& f = kGrainFields[k];
    if (f.file == GrainFile::NotStored || f.comp > 0) continue;
    const int cols = grain_section_columns(k);
    std::string members;
    for (int c = 0; c < (cols ? cols : 1); ++c) members += (c ? ", " : "") + quoted(kGrainFields[k + size_t(c)].member);
    out << sep << "    {\"name\": " << quoted(f.section) << ", \"dtype\": " << quoted(f.dtype) << ", \"shape\": [\"N\""
        << (cols ? ", " + std::to_string(cols) : std::string())
        << "], \"required\": " << (f.file == GrainFile::Required ? "true" : "false") << ", \"unit\": " << quoted(f.unit)
        << ", \"components\": [" << members << "]}";
    sep = ",\n";
  }
  out << "\n  ],\n";
}

void print_sections(std::ostream& out) {
  const std::vector<Section> all = state_to_sections(state_with_every_section());
  out << "  \"sections\": [\n";
  for (size_t k = 0; k < all.size(); ++k)
    out << "    {\"name\": " << quoted(all[k].name) << ", \"dtype\": " << quoted(dtype_name(all[k].dtype))
        << ", \"ndim\": " << int(all[k].ndim) << "}" << (k + 1 < all.size() ? "," : "") << "\n";
  out << "  ]\n";
}

}  // namespace

void print_schema_json(std::ostream& out) {
  out << "{\n  \"format_version\": " << kFormatVersion << ",\n";
  print_grain_fields(out);
  print_grain_sections(out);
  print_sections(out);
  out << "}\n";
}

}  // namespace tillsim
