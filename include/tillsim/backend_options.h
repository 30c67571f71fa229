// Typed choices of a backend, given to make_backend (as OpenMM passes platform properties to a
// Context): which CUDA device and kernels to use, the host memory and threads the CPU backend may take.
// Every choice of the CUDA backend gives the same bits; they exist for timing and testing.
// The CLI exposes them as `tillsim run` / `tillsim bench` flags (src/backend_flags.cpp).
#pragma once
#include <cstdint>
#include <string>

namespace tillsim {

// A grid of MPI ranks over x and y (docs/parallel.md): x parts along x times y along y; 0 x 0:
// none given (the program chooses).
struct RankGrid {
  int x = 0, y = 0;
  // int64: two counts of up to 6 digits each (--ranks-xy) multiply beyond an int.
  int64_t ranks() const { return int64_t(x) * y; }
  bool given() const { return x > 0 && y > 0; }
};

struct BackendOptions {
  // Contact gather of the CUDA backend: Auto picks lanes8 for small systems and one thread per
  // grain for large ones (CudaBackend::choose_gather_lanes); Thread, or N lanes per grain.
  enum class Gather { Auto, Thread, Warp, Lanes16, Lanes8 };
  // Jacobi solve of the CUDA fluid stage: Auto = Shared where the grid fits one block's shared
  // memory, else Block for small grids, else Sweeps (batches of sweep/check kernels).
  enum class FluidSolve { Auto, Shared, Block, Sweeps };
  // Watchdog scan of the CUDA backend: on the device (two words come back), or Host: the
  // reference scan of a full download.
  enum class WatchdogScan { Device, Host };
  // Contact search of both backends: Cells, the 27-cell walk every step (the reference order), or
  // Verlet, a list of candidates within a skin, rebuilt when a grain has moved more than half the
  // skin (physics/verlet_list.h; the same contacts, forces within round-off of the cell walk; the
  // CPU and CUDA backends give the same bits with either).
  enum class NeighbourList { Cells, Verlet };

  int device = 0;  // CUDA device index
  Gather gather = Gather::Auto;
  FluidSolve fluid_solve = FluidSolve::Auto;
  bool graphs = true;  // CUDA graphs for dry steps; false launches every kernel directly
  WatchdogScan watchdog_scan = WatchdogScan::Device;
  // Host memory the CPU backend may allocate, bytes; 0: MemAvailable of /proc/meminfo.
  uint64_t memory_limit_bytes = 0;
  // OpenMP threads of the CPU backend's loops; 0: OpenMP's own choice (OMP_NUM_THREADS, else one
  // per core).
  int threads = 0;
  NeighbourList neighbour_list = NeighbourList::Cells;
  // Skin of the Verlet list, a fraction of the largest grain diameter, in (0, 1].
  double skin = 0.1;
  // Processes of the MPI job the run is decomposed over (bricks along x and y, docs/parallel.md);
  // set by the program from its MPI session (1 without mpirun). Above 1: the CPU backend with the
  // Verlet list only, and every rank but 0 serves rank 0's backend (src/mpi/).
  int mpi_ranks = 1;
  // The rank grid px x py (px py = mpi_ranks) when given (--ranks-xy); else chosen for the domain.
  RankGrid ranks_xy{};
};

// Names as the CLI spells them ("auto", "thread", "warp", "lanes16", "lanes8"; "auto", "shared",
// "block", "sweeps"; "device", "host"; "cells", "verlet").
std::string to_string(BackendOptions::Gather g);
std::string to_string(BackendOptions::FluidSolve f);
std::string to_string(BackendOptions::WatchdogScan w);
std::string to_string(BackendOptions::NeighbourList l);

// The accepted names, comma separated ("auto, thread, warp, lanes16, lanes8").
std::string gather_names();
std::string fluid_solve_names();
std::string watchdog_scan_names();
std::string neighbour_list_names();

// Parse a name; throws InputError naming the flag and the accepted values, e.g.
// "--gather 'lane8': use one of auto, thread, warp, lanes16, lanes8".
BackendOptions::Gather parse_gather(const std::string& name);
BackendOptions::FluidSolve parse_fluid_solve(const std::string& name);
BackendOptions::WatchdogScan parse_watchdog_scan(const std::string& name);
BackendOptions::NeighbourList parse_neighbour_list(const std::string& name);

// "PXxPY" (e.g. "2x3", each part count 1 or more) as a grid; throws InputError naming --ranks-xy
// and the form.
RankGrid parse_rank_grid(const std::string& text);
std::string to_string(RankGrid g);  // "2x3"
// Empty unless o.ranks_xy is given for another rank count than o.mpi_ranks; then the one line.
std::string rank_grid_problem(const BackendOptions& o);

// Empty when `skin` is a usable Verlet skin (finite, in (0, 1]), else why not, e.g. "--skin 2: the
// skin is a fraction of the largest grain diameter in (0, 1], e.g. 0.1".
std::string skin_problem(double skin);

// Throws InputError (one line, naming the flag and the fix) for options that backend `kind`
// ("cpu", "cuda" or "auto") cannot take: a bad skin with the Verlet list, a run over several MPI
// ranks on the CUDA backend or without the Verlet list, or a rank grid (ranks_xy) of another
// rank count than the job's.
void check_backend_options(const std::string& kind, const BackendOptions& o);

}  // namespace tillsim
