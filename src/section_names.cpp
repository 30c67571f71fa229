// Near misses among section names: an unknown section one edit away from a known one is most
// likely a misspelt or damaged name, which a reader reports instead of skipping it in silence.
#include <algorithm>
#include <string>
#include <vector>

#include "tillsim/format.h"

namespace tillsim {
namespace {

// True when a and b differ by exactly one substitution, insertion, deletion or swap of neighbours.
bool one_edit_apart(const std::string& a, const std::string& b) {
  if (a == b) return false;
  const std::string& s = a.size() <= b.size() ? a : b;  // the shorter
  const std::string& l = a.size() <= b.size() ? b : a;
  if (l.size() - s.size() > 1) return false;
  size_t i = 0;
  while (i < s.size() && s[i] == l[i]) ++i;  // the first difference
  if (l.size() != s.size()) return s.compare(i, std::string::npos, l, i + 1, std::string::npos) == 0;
  if (s.compare(i + 1, std::string::npos, l, i + 1, std::string::npos) == 0) return true;  // substitution
  return i + 1 < s.size() && s[i] == l[i + 1] && s[i + 1] == l[i] &&
         s.compare(i + 2, std::string::npos, l, i + 2, std::string::npos) == 0;  // swap
}

}  // namespace

std::string near_miss_section_name(const std::string& name, const std::vector<std::string>& known) {
  if (std::find(known.begin(), known.end(), name) != known.end()) return {};
  for (const std::string& k : known)
    if (one_edit_apart(name, k)) return k;
  return {};
}

}  // namespace tillsim
