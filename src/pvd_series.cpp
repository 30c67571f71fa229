#include "tillsim/pvd_series.h"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <sstream>

#include "tillsim/error.h"

namespace tillsim {

namespace {

std::string xml_escape(const std::string& s) {
  std::string o;
  for (char c : s) {
    switch (c) {
      case '&':
        o += "&amp;";
        break;
      case '<':
        o += "&lt;";
        break;
      case '>':
        o += "&gt;";
        break;
      case '"':
        o += "&quot;";
        break;
      default:
        o += c;
    }
  }
  return o;
}

std::string xml_unescape(const std::string& s) {
  std::string o;
  for (size_t i = 0; i < s.size(); ++i) {
    if (s[i] != '&') {
      o += s[i];
      continue;
    }
    static const std::pair<const char*, char> ents[] = {
        {"&amp;", '&'}, {"&lt;", '<'}, {"&gt;", '>'}, {"&quot;", '"'}, {"&apos;", '\''}};
    bool done = false;
    for (const auto& [e, c] : ents) {
      const size_t n = std::char_traits<char>::length(e);
      if (s.compare(i, n, e) == 0) {
        o += c;
        i += n - 1;
        done = true;
        break;
      }
    }
    if (!done) o += s[i];
  }
  return o;
}

// The value of attribute `name` in the tag text `tag` ("" when absent).
bool attribute(const std::string& tag, const std::string& name, std::string& value) {
  size_t pos = 0;
  while ((pos = tag.find(name, pos)) != std::string::npos) {
    const bool starts =
        pos > 0 && (tag[pos - 1] == ' ' || tag[pos - 1] == '\t' || tag[pos - 1] == '\n' || tag[pos - 1] == '\r');
    size_t q = pos + name.size();
    while (q < tag.size() && (tag[q] == ' ' || tag[q] == '\t')) ++q;
    if (starts && q < tag.size() && tag[q] == '=') {
      ++q;
      while (q < tag.size() && (tag[q] == ' ' || tag[q] == '\t')) ++q;
      if (q < tag.size() && (tag[q] == '"' || tag[q] == '\'')) {
        const size_t end = tag.find(tag[q], q + 1);
        if (end == std::string::npos) return false;
        value = xml_unescape(tag.substr(q + 1, end - q - 1));
        return true;
      }
    }
    pos += name.size();
  }
  return false;
}

bool entry_less(const PvdEntry& a, const PvdEntry& b) {
  if (a.time != b.time) return a.time < b.time;
  if (a.part != b.part) return a.part < b.part;
  return a.file < b.file;
}

}  // namespace

void PvdSeries::load_existing(double t_max) {
  std::error_code ec;
  if (!std::filesystem::exists(path_, ec)) return;
  for (const PvdEntry& e : read(path_))
    if (e.time <= t_max) add(e.time, e.file, e.part);
}

void PvdSeries::add(double time, const std::string& file, int part) {
  for (PvdEntry& e : entries_) {
    if (e.file == file && e.part == part) {
      e.time = time;
      return;
    }
  }
  entries_.push_back({time, file, part});
}

std::vector<PvdEntry> PvdSeries::entries() const {
  std::vector<PvdEntry> e = entries_;
  std::stable_sort(e.begin(), e.end(), entry_less);
  return e;
}

void PvdSeries::write() const {
  std::ostringstream x;
  x << "<?xml version=\"1.0\"?>\n"
       "<VTKFile type=\"Collection\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n"
       "  <Collection>\n";
  x << std::setprecision(17);
  for (const PvdEntry& e : entries())
    x << "    <DataSet timestep=\"" << e.time << "\" group=\"\" part=\"" << e.part << "\" file=\"" << xml_escape(e.file)
      << "\"/>\n";
  x << "  </Collection>\n</VTKFile>\n";
  const std::string data = x.str();

  const std::string tmp = path_ + ".tmp";
  std::FILE* f = std::fopen(tmp.c_str(), "wb");
  if (!f) throw RunError("cannot write " + tmp + " (folder missing or not writable?)");
  const bool ok = std::fwrite(data.data(), 1, data.size(), f) == data.size() && std::fflush(f) == 0;
  if (std::fclose(f) != 0 || !ok) {
    std::remove(tmp.c_str());
    throw RunError("cannot write " + tmp + " completely (disk full?)");
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path_, ec);
  if (ec) throw RunError("cannot rename " + tmp + " to " + path_ + ": " + ec.message());
}

std::vector<PvdEntry> PvdSeries::read(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw InputError(path + ": cannot open the .pvd series");
  std::stringstream ss;
  ss << f.rdbuf();
  const std::string text = ss.str();
  if (text.find("type=\"Collection\"") == std::string::npos)
    throw InputError(path + ": not a VTK Collection (.pvd) file");
  std::vector<PvdEntry> out;
  size_t pos = 0;
  while ((pos = text.find("<DataSet", pos)) != std::string::npos) {
    const size_t end = text.find('>', pos);
    if (end == std::string::npos) throw InputError(path + ": unterminated DataSet element");
    const std::string tag = text.substr(pos, end - pos);
    pos = end;
    PvdEntry e;
    std::string v;
    if (!attribute(tag, "file", e.file)) throw InputError(path + ": a DataSet without a file attribute");
    if (attribute(tag, "timestep", v)) {
      try {
        e.time = std::stod(v);
      } catch (const std::exception&) {
        throw InputError(path + ": bad timestep \"" + v + "\"");
      }
    }
    if (attribute(tag, "part", v) && !v.empty()) {
      try {
        e.part = std::stoi(v);
      } catch (const std::exception&) {
        throw InputError(path + ": bad part \"" + v + "\"");
      }
    }
    out.push_back(e);
  }
  return out;
}

}  // namespace tillsim
