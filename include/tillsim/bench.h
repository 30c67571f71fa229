// `tillsim bench`: time steps of a dense in-memory packing on a backend.
#pragma once
#include <cstdint>
#include <ostream>
#include <string>

#include "tillsim/backend_options.h"

namespace tillsim {

struct BenchOptions {
  uint64_t grains = 1000000;  // approximate: rounded to a full lattice
  int64_t steps = 200;        // timed steps
  int64_t warmup = 20;        // untimed steps before
  std::string backend = "auto";
  BackendOptions backend_options;  // CUDA device and kernels, host memory limit
  int32_t max_contacts = 16;       // history slots per grain (about 6 grain + wall contacts each)
  // Pore-pressure grid: 0 = dry. Cells of fluid_cell grain diameters
  // (the seed's case: about 2), the fluid step every fluid_every grain steps, and the seed's
  // scaled fluid (eta 2.08e-7 Pa s, water's beta_f, k_c 3.5e-13 m^2).
  int fluid = 0;
  double fluid_cell = 2.0;                 // fluid cell edge, grain diameters
  int32_t fluid_every = 1;                 // n_dem
  std::string fluid_solver = "chebyshev";  // or "jacobi"
  // > 1: also time this many copies of the packing as an ensemble (each its own backend, advanced
  // in turn in chunks, as `tillsim run a.bin b.bin ...` does) next to the single copy.
  int32_t copies = 1;
};

// Build a jittered simple-cubic packing (spacing slightly below the diameter: ~6 contacts per
// grain, periodic x/y, bottom plane, fixed top wall, gravity), upload it, warm up, time `steps`
// steps and print the figures; with copies > 1 also the ensemble's (an ENSEMBLE line after the
// BENCH line), each copy checked to end in the single copy's state (RunError when not). Returns
// the process exit code (0).
int run_bench(const BenchOptions& opt, std::ostream& out);

}  // namespace tillsim
