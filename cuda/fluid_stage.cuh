// The pore-pressure stage of the CUDA backend (params.fluid.enabled): the fluid grid in device
// arrays and the stage order of CpuBackend (the reference), kernel for loop.
//
// One fluid step (every n_dem grain steps, after the contact gather):
//   begin (1 thread: the drained face from the device top wall, p_top at the device clock), porosity
//   (unless fixed_porosity), the rows (source, p_old, coefficients, Dirichlet layers; the
//   Chebyshev bound's block maxima), then Jacobi sweeps p <-> p_next
//   enqueued in batches. Every kJacobiCheckEvery-th sweep (and the max_iter-th) writes per-block
//   maxima of (|dp|, |p|) and a one-block check kernel combines them (order-free max: the CPU
//   takes the same number of sweeps), stores the residual and sets a device `done` flag; every
//   sweep and check after it returns at once. The host reads one FluidScalars (pinned) per batch:
//   the first batch is the previous step's sweep count, so a warm-started step normally costs one
//   host sync; an unconverged batch doubles. Then the gradient. Every step: the fluid force per grain.
// Non-convergence is counted on the host exactly as the CPU backend counts it (same RunError).
// Grids of up to kBlockSolveMaxCells cells run all sweeps of a step in one one-block kernel instead
// (same bits and sweep counts; BackendOptions::FluidSolve::Sweeps forces the batches).
// The data-dependent sweep count does not fit a fixed CUDA graph: the backend runs steps with the
// fluid on outside graphs (see CudaBackend::advance).
#pragma once
#include <cuda_runtime.h>

#include "device_buffer.cuh"
#include "fluid_kernels.cuh"
#include "tillsim/backend.h"
#include "tillsim/backend_options.h"
#include "tillsim/fluid_solve_log.h"
#include "tillsim/state.h"

namespace tillsim::gpu {

class FluidStage {
 public:
  // solve: which Jacobi solve the fluid steps run (checked against the grid at upload).
  explicit FluidStage(BackendOptions::FluidSolve solve = BackendOptions::FluidSolve::Auto) : solve_(solve) {}
  ~FluidStage();
  FluidStage(const FluidStage&) = delete;
  FluidStage& operator=(const FluidStage&) = delete;

  bool enabled() const { return on_; }
  // After the grains, the device scalars and (at step 0) the priming contacts are on the device:
  // fluid arrays from the file (or defaults), and at step 0 the Dirichlet layers, the porosity of
  // the packing and the fluid force added to F(0). `v` is the current slot order (sorted at step 0).
  void upload(const State& s, const CellGrid& cg, const GrainView& v, const DeviceScalars* sc, cudaStream_t stream);
  // After the contact stage of a step (grains in `v`, clock and step of the device not yet
  // advanced): the fluid step when (step + 1) % n_dem == 0, then the fluid force of every grain.
  // marks (profiling, else null): three events recorded after the porosity gather, the solve and
  // the forces.
  void after_contacts(const GrainView& v, const DeviceScalars* sc, cudaStream_t stream, cudaEvent_t* marks = nullptr);
  // Fluid arrays into s.fluid; `ids` are the grain ids of the current slots (host copy).
  void download(State& s, const uint32_t* ids, cudaStream_t stream);
  void set_params(const SimParams& p) { params_ = p; }
  void fill_status(BackendStatus& st) const;
  uint64_t bytes() const;
  // What upload() allocates for n_grains and a grid of n_cells cells (0: the fluid off).
  static uint64_t bytes_for(uint32_t n_grains, uint64_t n_cells);

 private:
  enum CellArray {
    kP0,
    kP1,
    kPOld,
    kPhi,
    kDphi,
    kK,
    kVX,
    kVY,
    kVZ,
    kSrc,
    kGX,
    kGY,
    kGZ,
    kFaceX,
    kFaceY,
    kFaceZ,
    kB,
    kInvDiag,  // the rows of the current fluid step (darcy_prepare_cell)
    kCellArrays
  };
  FluidView view() const;  // p = current pressure buffer, p_next = the other
  void solve(const DeviceScalars* sc, cudaStream_t stream);
  // The sweep/check kernels in batches, one host read of the scalars per batch.
  FluidScalars solve_in_batches(cudaStream_t stream);
  FluidScalars read_scalars(cudaStream_t stream);  // waits for the stream
  // Sets block_solve_ / shared_solve_ from solve_ for a grid of nc cells; RunError when a forced
  // solve cannot run it.
  void choose_solve(size_t nc);
  void forces(const GrainView& v, cudaStream_t stream);
  void gradients(cudaStream_t stream) { launch_fluid_gradient(grid_, view(), stream); }

  BackendOptions::FluidSolve solve_ = BackendOptions::FluidSolve::Auto;
  bool on_ = false;
  SimParams params_{};
  CellGrid cgrid_{};
  FluidGrid grid_{};
  uint32_t n_grains_ = 0;
  int pcur_ = 0;      // which of kP0/kP1 holds p
  int64_t step_ = 0;  // host mirror of the device step count (advance runs exactly n steps)
  DeviceBuffer<Real> cell_[kCellArrays];
  DeviceBuffer<Real> ff_[3];  // fluid force per grain, slot order
  DeviceBuffer<JacobiResidual> block_res_;
  DeviceBuffer<FluidScalars> scalars_;
  FluidScalars* host_scalars_ = nullptr;  // pinned read-back of scalars_
  FluidSolveLog log_;                     // sweeps, residual, unconverged counts (shared with the CPU backend)
  int32_t batch_hint_ = 0;                // sweeps of the last fluid step (first batch of the next)
  bool block_solve_ = false;              // small grid: launch_jacobi_solve_block (solve_)
  bool shared_solve_ = false;             // ... with the grid in shared memory
};

}  // namespace tillsim::gpu
