// `tillsim vtk`: snapshot files -> VTK frames and .pvd series, converted in parallel.
#include <algorithm>
#include <atomic>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <limits>
#include <map>
#include <mutex>
#include <new>
#include <regex>
#include <thread>

#include "tillsim/error.h"
#include "tillsim/format.h"
#include "tillsim/output_dir.h"
#include "tillsim/vtk_writer.h"

namespace tillsim {

int64_t snapshot_index(const std::string& path, const State& s) {
  static const std::regex re(R"(\.output([0-9]+)\.bin$)");
  const std::string base = std::filesystem::path(path).filename().string();
  std::smatch m;
  if (std::regex_search(base, m, re)) {
    try {
      return std::stoll(m[1].str());
    } catch (const std::exception&) {}
  }
  return std::max<int64_t>(0, s.time.file_index - 1);
}

std::vector<VtkFrame> convert_snapshots_to_vtk(const std::vector<std::string>& files, const VtkConvertOptions& opt) {
  require_vtk();
  struct Done {
    VtkFrame frame;
    std::string dir, name;
  };
  std::vector<Done> done(files.size());
  std::atomic<size_t> next{0};
  std::atomic<bool> failed{false};
  std::exception_ptr error;
  std::mutex mu;

  auto work = [&]() {
    while (!failed.load()) {
      const size_t i = next.fetch_add(1);
      if (i >= files.size()) return;
      try {
        const State s = read_state(files[i]);
        std::string dir = opt.output_dir;
        if (dir.empty()) {
          dir = std::filesystem::path(files[i]).parent_path().string();
          if (dir.empty()) dir = ".";
        }
        prepare_output_dir(dir, opt.output_dir.empty() ? "the snapshot's folder" : "--output-dir");
        done[i].frame = write_vtk_frame(s, dir, snapshot_index(files[i], s), opt.vtk);
        done[i].dir = dir;
        done[i].name = s.name;
        if (!opt.quiet) {
          std::lock_guard<std::mutex> lock(mu);
          std::fprintf(stderr, "tillsim vtk: %s -> %s\n", files[i].c_str(), done[i].frame.files.front().second.c_str());
        }
      } catch (const std::bad_alloc&) {  // named here, where the file is known
        std::lock_guard<std::mutex> lock(mu);
        if (!error)
          error = std::make_exception_ptr(
              RunError(files[i] + ": out of memory while converting it: convert fewer files at once (--jobs)"));
        failed.store(true);
      } catch (...) {
        std::lock_guard<std::mutex> lock(mu);
        if (!error) error = std::current_exception();
        failed.store(true);
      }
    }
  };
  int jobs = opt.jobs > 0 ? opt.jobs : int(std::thread::hardware_concurrency());
  jobs = std::max(1, std::min<int>(jobs, int(files.size())));
  std::vector<std::thread> pool;
  for (int j = 1; j < jobs; ++j) pool.emplace_back(work);
  work();
  for (auto& t : pool) t.join();
  if (error) std::rethrow_exception(error);

  // One series per (folder, run, kind), merged with the frames an earlier conversion listed.
  std::map<std::string, std::unique_ptr<PvdSeries>> series;
  for (const Done& d : done) {
    for (const auto& [kind, path] : d.frame.files) {
      const std::string pvd = vtk_pvd_path(d.dir, d.name, kind);
      auto it = series.find(pvd);
      if (it == series.end()) {
        it = series.emplace(pvd, std::make_unique<PvdSeries>(pvd)).first;
        it->second->load_existing(std::numeric_limits<double>::infinity());
      }
      it->second->add(d.frame.time, std::filesystem::path(path).filename().string());
    }
  }
  for (auto& [path, s] : series) {
    s->write();
    if (!opt.quiet) std::fprintf(stderr, "tillsim vtk: %s (%zu frames)\n", path.c_str(), s->entries().size());
  }
  std::vector<VtkFrame> out;
  out.reserve(done.size());
  for (Done& d : done) out.push_back(std::move(d.frame));
  return out;
}

}  // namespace tillsim
