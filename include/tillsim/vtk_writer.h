// VTK XML output for ParaView (conventions: README "ParaView"). Grains -> .vtu (one VTK_VERTEX
// cell per grain, SI point arrays), walls -> .vtp (one quad per active wall), fluid grid -> .vti
// (cell data), and a .pvd series per run and kind. Appended raw binary, zlib, UInt64 headers.
//
// This header names no VTK type: it is included by the driver and the program, which build
// without VTK. src/vtk_writer.cpp implements it with the VTK library; src/vtk_unavailable.cpp
// (built when VTK is not found) throws InputError saying how to get it.
#pragma once
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "tillsim/pvd_series.h"
#include "tillsim/state.h"

namespace tillsim {

// zlib level of the default output. With Z_RLE (below) and Float32 arrays one frame of 1e6 grains
// takes about 1 s on one core and 0.44 of the size of Float64 uncompressed appended binary
// (measurements: README "ParaView"; tests/vtk_bench_tool.cpp).
constexpr int kVtkDefaultCompressionLevel = 1;

struct VtkOptions {
  bool ascii = false;                                   // ASCII data arrays (debugging)
  int compression_level = kVtkDefaultCompressionLevel;  // zlib 1..9; 0: uncompressed appended binary
  // Grain arrays (and points) as Float64 instead of Float32. Float32 (7 significant digits) is plenty
  // for viewing and halves the files; the .bin snapshot keeps the exact state.
  bool double_precision = false;
  // zlib's run-length strategy (Z_RLE): ordinary zlib blocks, about 3x faster than the default
  // strategy on floating-point data, files ~6 % larger (1e6 grains). false: the default strategy.
  bool zlib_rle = true;
};

// Whether this build can write VTK files.
bool vtk_available();
// One line: how to get a build with VTK.
std::string vtk_unavailable_message();
// Throws InputError(vtk_unavailable_message()) when !vtk_available().
void require_vtk();

// The pore-pressure grid and its coupling, as the VTK writer needs it (a hook for the fluid solver:
// fill it from the fluid state and pass it to write_vtk_frame / VtkRunWriter::write).
// Cell arrays have nx*ny*nz entries, x fastest, then y, then z; vector arrays 3 per cell (x, y, z).
// Empty arrays are not written.
struct FluidFrame {
  int nx = 0, ny = 0, nz = 0;                   // cells per axis
  Vec3 origin{0, 0, 0};                         // lower corner of cell (0, 0, 0), m
  Vec3 spacing{1, 1, 1};                        // cell size, m
  std::vector<double> pressure;                 // Pa
  std::vector<double> porosity;                 // -
  std::vector<double> permeability;             // m^2
  std::vector<double> dphi_dt;                  // 1/s
  std::vector<double> darcy_flux;               // m/s, 3 per cell
  std::vector<double> relative_fluid_velocity;  // m/s, 3 per cell
  // Per grain, id order (3 per grain for vectors); written into the grains' .vtu when not empty.
  std::vector<double> grain_fluid_force;      // N
  std::vector<double> grain_pressure;         // Pa
  std::vector<double> grain_stability_ratio;  // -; NaN where infinite (no vertical contact load)
  size_t cells() const { return size_t(nx) * size_t(ny) * size_t(nz); }
};

// The hook of the fluid solver: fills `out` from the state's pore-pressure grid and returns true, or
// returns false when the state has no fluid (src/vtk_fluid.cpp). write_vtk_frame calls it when
// it is given no FluidFrame.
bool make_fluid_frame(const State& s, FluidFrame& out);

// Single files, each written atomically (PATH.tmp, then renamed). Throw RunError naming the path.
void write_grains_vtu(const State& s, const std::string& path, const VtkOptions& opt,
                      const FluidFrame* fluid = nullptr);
void write_walls_vtp(const State& s, const std::string& path, const VtkOptions& opt);
void write_fluid_vti(const FluidFrame& f, const std::string& path, const VtkOptions& opt);

// DIR/NAME.KIND.NNNNN.EXT (KIND grains -> .vtu, walls -> .vtp, fluid -> .vti) and DIR/NAME.KIND.pvd.
std::string vtk_frame_path(const std::string& dir, const std::string& name, const std::string& kind, int64_t index);
std::string vtk_pvd_path(const std::string& dir, const std::string& name, const std::string& kind);

struct VtkFrame {
  double time = 0;
  int64_t index = 0;
  std::vector<std::pair<std::string, std::string>> files;  // (kind, path)
};

// Writes the grains and walls (and, with `fluid`, the fluid grid) of a state as frame `index`.
VtkFrame write_vtk_frame(const State& s, const std::string& dir, int64_t index, const VtkOptions& opt,
                         const FluidFrame* fluid = nullptr);

// The VTK side of a run: frames beside the snapshots and a .pvd per kind, rewritten after each frame.
class VtkRunWriter {
 public:
  // A fresh run (`continued` false) starts new series; a continued run keeps the entries of the
  // existing series up to time `t0` (later frames are rewritten by this run).
  VtkRunWriter(std::string dir, std::string name, VtkOptions opt, bool continued, double t0);
  void write(const State& s, int64_t index, const FluidFrame* fluid = nullptr);

 private:
  PvdSeries& series(const std::string& kind);
  std::string dir_, name_;
  VtkOptions opt_;
  bool continued_;
  double t0_;
  std::vector<std::pair<std::string, std::unique_ptr<PvdSeries>>> series_;
};

// `tillsim vtk`: converts snapshot files (in parallel, `jobs` threads; 0: hardware threads) into
// frames in `output_dir` (empty: beside each snapshot), then writes the .pvd of each run from the
// converted frames (merged with an existing series) sorted by time. Returns the frames written.
struct VtkConvertOptions {
  std::string output_dir;
  int jobs = 0;
  VtkOptions vtk;
  bool quiet = false;
};
std::vector<VtkFrame> convert_snapshots_to_vtk(const std::vector<std::string>& files, const VtkConvertOptions& opt);

// The index of a snapshot: NNNNN of NAME.outputNNNNN.bin, else the state's file_index - 1 (>= 0).
int64_t snapshot_index(const std::string& path, const State& s);

}  // namespace tillsim
