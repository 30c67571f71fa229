// vtk_bench_tool [N] [LEVEL...] [--from SNAPSHOT]: times one VTK frame of N grains (default 1e6) on
// this thread at each zlib level (0: uncompressed appended) and prints the file sizes.
// The grains are random (positions in a box, radii +-5 %, velocities, forces, torques, contacts,
// flags) unless --from gives a snapshot, whose grains are then repeated (shifted upwards) to N.
#include <time.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "tillsim/format.h"
#include "tillsim/vtk_writer.h"

using namespace tillsim;

static State random_state(size_t n) {
  State s;
  s.name = "bench";
  s.params.domain.length = {1, 1, 2};
  s.params.top.mode = int32_t(TopWallMode::kStress);
  s.params.top.z = 1.5;
  s.time.t = 1.25;
  GrainArrays& g = s.grains;
  g.resize(n);
  std::mt19937_64 rng(42);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> nd(0, 1);
  for (size_t i = 0; i < n; ++i) {
    g.x[i] = u(rng), g.y[i] = u(rng), g.z[i] = 1.5 * u(rng);
    g.radius[i] = 0.005 * (1 + 0.05 * (2 * u(rng) - 1));
    g.vx[i] = 0.01 * nd(rng), g.vy[i] = 0.01 * nd(rng), g.vz[i] = 0.01 * nd(rng);
    g.wx[i] = nd(rng), g.wy[i] = nd(rng), g.wz[i] = nd(rng);
    g.fx[i] = nd(rng), g.fy[i] = nd(rng), g.fz[i] = nd(rng);
    g.tx[i] = 1e-3 * nd(rng), g.ty[i] = 1e-3 * nd(rng), g.tz[i] = 1e-3 * nd(rng);
    g.n_contacts[i] = uint32_t(u(rng) * 12);
    g.flags[i] = g.z[i] < 0.02 ? uint32_t(kFlagFixed) : 0u;
  }
  s.history.clear_for(n);
  return s;
}

static State tiled_state(const std::string& path, size_t n) {
  const State src = read_state(path);
  State s = src;
  const size_t m = src.grains.size();
  GrainArrays& g = s.grains;
  g.resize(n);
  const double h = double(src.params.domain.length.z);
  for (size_t i = m; i < n; ++i) {
    const size_t j = i % m, k = i / m;
    g.x[i] = src.grains.x[j], g.y[i] = src.grains.y[j], g.z[i] = src.grains.z[j] + Real(double(k) * h);
    g.radius[i] = src.grains.radius[j];
    g.vx[i] = src.grains.vx[j], g.vy[i] = src.grains.vy[j], g.vz[i] = src.grains.vz[j];
    g.wx[i] = src.grains.wx[j], g.wy[i] = src.grains.wy[j], g.wz[i] = src.grains.wz[j];
    g.fx[i] = src.grains.fx[j], g.fy[i] = src.grains.fy[j], g.fz[i] = src.grains.fz[j];
    g.tx[i] = src.grains.tx[j], g.ty[i] = src.grains.ty[j], g.tz[i] = src.grains.tz[j];
    g.n_contacts[i] = src.grains.n_contacts[j];
    g.flags[i] = src.grains.flags[j];
  }
  s.history.clear_for(n);
  return s;
}

int main(int argc, char** argv) {
  size_t n = 1000000;
  std::vector<int> levels;
  std::string from, dir = "vtk_bench";
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--from" && i + 1 < argc)
      from = argv[++i];
    else if (a == "--dir" && i + 1 < argc)
      dir = argv[++i];
    else if (a.rfind("N=", 0) == 0)
      n = size_t(std::atof(a.c_str() + 2));
    else
      levels.push_back(std::atoi(a.c_str()));
  }
  if (levels.empty()) levels = {0, kVtkDefaultCompressionLevel};
  const bool dbl = std::getenv("VTK_BENCH_DOUBLE") != nullptr;
  std::filesystem::create_directories(dir);
  std::printf("threads: 1 (this one); files in %s\n", dir.c_str());
  const State s = from.empty() ? random_state(n) : tiled_state(from, n);
  std::printf("%zu grains (%s)\n", s.grains.size(), from.empty() ? "random" : from.c_str());
  double raw = 0;
  for (int level : levels) {
    VtkOptions o;
    o.compression_level = level;
    o.double_precision = dbl;
    o.zlib_rle = std::getenv("VTK_BENCH_DEFAULT_STRATEGY") == nullptr;
    const std::string path = dir + "/bench.l" + std::to_string(level) + ".vtu";
    double best = 1e30, best_cpu = 1e30;
    for (int rep = 0; rep < 3; ++rep) {
      timespec c0, c1;
      clock_gettime(CLOCK_THREAD_CPUTIME_ID, &c0);
      const auto t0 = std::chrono::steady_clock::now();
      write_grains_vtu(s, path, o);
      best = std::min(best, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
      clock_gettime(CLOCK_THREAD_CPUTIME_ID, &c1);
      best_cpu = std::min(best_cpu, double(c1.tv_sec - c0.tv_sec) + 1e-9 * double(c1.tv_nsec - c0.tv_nsec));
    }
    const double bytes = double(std::filesystem::file_size(path));
    if (level == 0) raw = bytes;
    std::printf("%s %s level %d: %.3f s wall, %.3f s thread CPU, %.1f MB%s\n", dbl ? "Float64" : "Float32",
                o.zlib_rle ? "Z_RLE" : "default strategy", level, best, best_cpu, bytes / 1e6,
                raw > 0 ? (" (" + std::to_string(bytes / raw) + " of uncompressed)").c_str() : "");
  }
  return 0;
}
