// VTK frames of a run: file names, one frame (grains, walls, fluid) and the .pvd series per kind.
#include <cstdio>
#include <filesystem>
#include <cmath>

#include "tillsim/error.h"
#include "tillsim/vtk_writer.h"

namespace tillsim {

namespace {

const char* extension_of(const std::string& kind) {
  if (kind == "grains") return ".vtu";
  if (kind == "walls") return ".vtp";
  if (kind == "fluid") return ".vti";
  throw std::logic_error("unknown VTK kind " + kind);
}

}  // namespace

std::string vtk_frame_path(const std::string& dir, const std::string& name, const std::string& kind, int64_t index) {
  char num[32];
  std::snprintf(num, sizeof num, "%05lld", static_cast<long long>(index));
  return (std::filesystem::path(dir) / (name + "." + kind + "." + num + extension_of(kind))).string();
}

std::string vtk_pvd_path(const std::string& dir, const std::string& name, const std::string& kind) {
  return (std::filesystem::path(dir) / (name + "." + kind + ".pvd")).string();
}

VtkFrame write_vtk_frame(const State& s, const std::string& dir, int64_t index, const VtkOptions& opt,
                         const FluidFrame* fluid) {
  require_vtk();
  FluidFrame own;
  if (!fluid && make_fluid_frame(s, own)) fluid = &own;
  VtkFrame f;
  f.time = double(s.time.t);
  f.index = index;
  const std::string grains = vtk_frame_path(dir, s.name, "grains", index);
  write_grains_vtu(s, grains, opt, fluid);
  f.files.emplace_back("grains", grains);
  const std::string walls = vtk_frame_path(dir, s.name, "walls", index);
  write_walls_vtp(s, walls, opt);
  f.files.emplace_back("walls", walls);
  if (fluid && fluid->cells() > 0) {
    const std::string fl = vtk_frame_path(dir, s.name, "fluid", index);
    write_fluid_vti(*fluid, fl, opt);
    f.files.emplace_back("fluid", fl);
  }
  return f;
}

VtkRunWriter::VtkRunWriter(std::string dir, std::string name, VtkOptions opt, bool continued, double t0)
    : dir_(std::move(dir)), name_(std::move(name)), opt_(opt), continued_(continued), t0_(t0) {
  require_vtk();
}

PvdSeries& VtkRunWriter::series(const std::string& kind) {
  for (auto& [k, s] : series_)
    if (k == kind) return *s;
  auto s = std::make_unique<PvdSeries>(vtk_pvd_path(dir_, name_, kind));
  // A continued run keeps the frames up to its snapshot (a hair of slack for the time's last bits).
  if (continued_) s->load_existing(t0_ + 1e-9 * (1 + std::abs(t0_)));
  series_.emplace_back(kind, std::move(s));
  return *series_.back().second;
}

void VtkRunWriter::write(const State& s, int64_t index, const FluidFrame* fluid) {
  const VtkFrame f = write_vtk_frame(s, dir_, index, opt_, fluid);
  for (const auto& [kind, path] : f.files) {
    PvdSeries& ser = series(kind);
    ser.add(f.time, std::filesystem::path(path).filename().string());
    ser.write();
  }
}

}  // namespace tillsim
