#include "tillsim/run/run_outputs.h"

#include <algorithm>
#include <filesystem>
#include <optional>
#include <system_error>

#include "tillsim/error.h"

namespace fs = std::filesystem;

namespace tillsim {

namespace {

bool starts_with(const std::string& s, const std::string& p) { return s.compare(0, p.size(), p) == 0; }
bool ends_with(const std::string& s, const std::string& p) {
  return s.size() >= p.size() && s.compare(s.size() - p.size(), p.size(), p) == 0;
}

// The number in s[from, size - suffix) if that is all digits; nothing otherwise.
std::optional<int64_t> number_between(const std::string& s, size_t from, const std::string& suffix) {
  if (!ends_with(s, suffix) || s.size() < from + suffix.size() + 1) return std::nullopt;
  const std::string d = s.substr(from, s.size() - suffix.size() - from);
  if (d.size() > 18 || !std::all_of(d.begin(), d.end(), [](char ch) { return ch >= '0' && ch <= '9'; }))
    return std::nullopt;
  return std::stoll(d);
}

// Whether file name f (no .tmp) is an output of a run of NAME; sets index and snapshot.
bool classify(const std::string& f, const std::string& name, RunOutputFile& out) {
  if (f == name + ".status" || f == name + ".crash.bin" || f == name + ".log.tsv") return true;
  const std::string stem = name + ".";
  if (!starts_with(f, stem)) return false;
  if (starts_with(f, stem + "output")) {
    if (const auto k = number_between(f, stem.size() + 6, ".bin")) {
      out.index = *k;
      out.snapshot = true;
      return true;
    }
  }
  for (const auto& [kind, ext] :
       {std::pair<std::string, std::string>{"grains", ".vtu"}, {"walls", ".vtp"}, {"fluid", ".vti"}}) {
    if (f == stem + kind + ".pvd") return true;
    if (!starts_with(f, stem + kind + ".")) continue;
    if (const auto k = number_between(f, stem.size() + kind.size() + 1, ext)) {
      out.index = *k;
      return true;
    }
  }
  return false;
}

std::string file_name(const std::string& path) { return fs::path(path).filename().string(); }

// "a, b, c" or "a … z (N snapshots)" for the message.
std::string name_files(const std::vector<RunOutputFile>& files, const std::string& what) {
  if (files.size() <= 3) {
    std::string s;
    for (const RunOutputFile& f : files) s += (s.empty() ? "" : ", ") + f.path;
    return s;
  }
  return files.front().path + " … " + file_name(files.back().path) + " (" + std::to_string(files.size()) + " " + what +
         ")";
}

void remove_file(const std::string& path) {
  std::error_code ec;
  if (!fs::remove(path, ec) && ec) throw RunError("cannot remove " + path + ": " + ec.message());
}

bool same_file(const std::string& a, const std::string& b) {
  std::error_code ec;
  return fs::equivalent(a, b, ec);
}

}  // namespace

std::vector<RunOutputFile> list_run_outputs(const std::string& output_dir, const std::string& name) {
  std::vector<RunOutputFile> out;
  std::error_code ec;
  for (fs::directory_iterator it(output_dir, ec), end; !ec && it != end; it.increment(ec)) {
    std::error_code kind;
    if (!it->is_regular_file(kind)) continue;  // (a folder of that name is no output)
    std::string f = it->path().filename().string();
    RunOutputFile r;
    r.partial = ends_with(f, ".tmp");
    if (r.partial) f.resize(f.size() - 4);
    if (!classify(f, name, r)) continue;
    r.path = it->path().string();
    out.push_back(std::move(r));
  }
  std::sort(out.begin(), out.end(), [](const RunOutputFile& a, const RunOutputFile& b) {
    return a.index != b.index ? a.index < b.index : a.path < b.path;
  });
  return out;
}

std::string newest_snapshot(const std::string& output_dir, const std::string& name) {
  std::string best;
  int64_t k = -1;
  for (const RunOutputFile& f : list_run_outputs(output_dir, name))
    if (f.snapshot && !f.partial && f.index > k) {
      k = f.index;
      best = f.path;
    }
  return best;
}

std::string remove_partial_outputs(const std::string& output_dir, const std::string& name) {
  std::string gone;
  for (const RunOutputFile& f : list_run_outputs(output_dir, name))
    if (f.partial) {
      remove_file(f.path);
      gone += " " + file_name(f.path);
    }
  return gone.empty() ? gone : "removed the partial files of an interrupted run of " + name + ":" + gone;
}

namespace {

// The files of an earlier run that a run claiming c would overwrite or leave in its series, and
// the snapshots among them; refused unless c.existing is kOverwrite.
void files_in_the_way(const OutputClaim& c, std::vector<RunOutputFile>& in_the_way,
                      std::vector<RunOutputFile>& snapshots) {
  for (const RunOutputFile& f : list_run_outputs(c.output_dir, c.name)) {
    if (f.partial || same_file(f.path, c.input)) continue;  // (the input itself never is)
    const bool numbered = f.index >= 0;
    if (numbered ? f.index >= c.first_index : c.fresh) in_the_way.push_back(f);
    if (f.snapshot && f.index >= c.first_index) snapshots.push_back(f);
  }
  if (snapshots.empty() || c.existing == ExistingOutputs::kOverwrite) return;
  const std::string fix =
      ": carry that series on with --continue, replace it with --overwrite, or give this run another --output-dir";
  if (c.fresh)
    throw InputError(name_files(snapshots, "snapshots") + ": snapshots of an earlier run of " + c.name +
                     " (this run would overwrite them or mix with them)" + fix);
  throw InputError(name_files(snapshots, "snapshots") + ": snapshots after the time of " + c.input +
                   " (this run would overwrite them and leave the rest in its series)" + fix);
}

}  // namespace

void check_run_outputs(const OutputClaim& c) {
  std::vector<RunOutputFile> in_the_way, snapshots;
  files_in_the_way(c, in_the_way, snapshots);
}

std::string claim_run_outputs(const OutputClaim& c) {
  std::vector<RunOutputFile> in_the_way, snapshots;
  files_in_the_way(c, in_the_way, snapshots);
  if (snapshots.empty()) return "";  // (status and series files alone: rewritten, nothing mixes)
  for (const RunOutputFile& f : in_the_way) remove_file(f.path);
  return "--overwrite: removed " + std::to_string(in_the_way.size()) + " files of an earlier run of " + c.name + " (" +
         name_files(snapshots, "snapshots") + ")";
}

}  // namespace tillsim
