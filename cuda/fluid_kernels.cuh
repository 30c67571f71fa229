// Launchers of the pore-pressure kernels (seed eq. 5). Each kernel is thin: one thread per fluid
// cell (or per grain), calling the TILLSIM_HD functions of tillsim/physics/fluid.h exactly as the
// CPU loops of CpuBackend::fluid_grain_to_grid / fluid_solve / fluid_forces do.
#pragma once
#include <cuda_runtime.h>

#include "device_scalars.cuh"
#include "tillsim/physics/fluid.h"

namespace tillsim::gpu {

// Per fluid step scalars kept on the device: the Dirichlet layer and value of the step, and the
// state of the Jacobi iteration (set by the check kernel, read back once per batch of sweeps).
struct FluidScalars {
  Real p_top;          // p_top(t) of this fluid step, Pa
  Real residual;       // scaled residual of the last checked sweep
  Real rho2;           // Chebyshev: square of the bound of J's spectrum (launch_chebyshev_begin)
  Real omega[2];       // Chebyshev: omega_m of sweep m in omega[m & 1] (sweep m writes the next)
  DrainedFace face;    // the drained face of this fluid step: first Dirichlet layer, column, gap
  int32_t done;        // 1 once a checked sweep met the tolerance: later sweeps return at once
  int32_t iterations;  // sweep index of the last checked sweep
  int32_t pad;
};

// Threads per block of the per-cell kernels; the sweep writes one JacobiResidual per block.
constexpr int kFluidBlock = 256;
inline uint32_t fluid_blocks(uint32_t n) { return (n + kFluidBlock - 1) / kFluidBlock; }

// Start of a fluid step: face = fluid_drained_face(grid, sc->top), p_top = fluid_p_top(fp,
// clock_step(sc->t, t_ahead)) (t_ahead = dt inside a step, whose clock the device advances only in
// the next kernel: the CPU's clock after the step; 0 at upload), done = iterations = 0, residual = 0.
void launch_fluid_begin(const FluidGrid& g, const FluidParams& fp, const DeviceScalars* sc, FluidScalars* fs,
                        Real t_ahead, cudaStream_t stream);

// fluid_cell_porosity of every cell (gather over the grains of the contact cells of `v`).
void launch_fluid_porosity(const GrainView& v, const CellGrid& cg, const FluidGrid& g, const FluidParams& fp,
                           const FluidView& f, Real dt_f, int32_t first, cudaStream_t stream);

// darcy_prepare_cell of every cell (source, p_old = p, the rows of this fluid step, the Dirichlet
// layers at and above fs->face.layer take fs->p_top); each block writes the max of its cells' Jacobi
// ratios to block_out[blockIdx.x].max_dp (fluid_blocks entries: the Chebyshev bound's input).
void launch_fluid_prepare(const FluidGrid& g, const FluidParams& fp, const FluidView& f, Real dt_f,
                          const FluidScalars* fs, JacobiResidual* block_out, cudaStream_t stream);

// Only the Dirichlet layers: p = fs->p_top at and above fs->face.layer (the upload of a fresh run).
void launch_fluid_dirichlet(const FluidGrid& g, const FluidView& f, const FluidScalars* fs, cudaStream_t stream);

// Chebyshev (fluid/solver = 1), after launch_fluid_prepare: fs->rho2 = (max of the n_blocks block
// maxima)^2 and fs->omega[1] = 1 (omega_1).
void launch_chebyshev_begin(const JacobiResidual* block_in, uint32_t n_blocks, FluidScalars* fs, cudaStream_t stream);

// Sweep `it` (from 1) f.p -> f.p_next, skipped when fs->done: darcy_jacobi_update, and with
// fp.solver = Chebyshev the extrapolation chebyshev_update with f.p_next's old value and
// fs->omega[it & 1] (block 0 writes omega_{it+1} into the other slot). check: each block also
// writes the max-combined JacobiResidual of its cells to block_out[blockIdx.x].
void launch_jacobi_sweep(const FluidGrid& g, const FluidParams& fp, const FluidView& f, FluidScalars* fs, bool check,
                         int32_t it, JacobiResidual* block_out, cudaStream_t stream);

// After a checked sweep `it`: combine the n_blocks block results (one block, fixed order), set
// fs->residual, fs->iterations = it and fs->done when sched.converged(residual). Skipped when fs->done.
void launch_jacobi_check(const JacobiResidual* block_in, uint32_t n_blocks, FluidScalars* fs,
                         const JacobiSchedule& sched, int32_t it, cudaStream_t stream);

// Grids of at most kBlockSolveMaxCells cells: the whole solve of a fluid step in one kernel of one
// block (launch_jacobi_solve_block), after launch_fluid_prepare: the Chebyshev bound from the
// prepare kernel's block maxima `bound_in` (written to fs->rho2), the same sweeps
// (darcy_jacobi_update, chebyshev_update) and the same check cadence and test as the sweep/check
// kernels, with __syncthreads between sweeps instead of kernel boundaries — bit-identical results
// and sweep counts, one launch instead of ~1.25 per sweep. Sets fs->residual, fs->iterations and
// fs->done like the check kernel.
// shared: the sweeps run on copies of p, p_next and the rows in shared memory (7 x n_cells Reals;
// the same bits, no global traffic between sweeps): only where shared_solve_fits(n_cells), and
// after prepare_shared_solve(n_cells) (it raises the kernel's dynamic shared-memory limit).
constexpr uint32_t kBlockSolveThreads = 1024;
constexpr uint32_t kBlockSolveMaxCells = 8192;
void launch_jacobi_solve_block(const FluidGrid& g, const FluidParams& fp, const FluidView& f, FluidScalars* fs,
                               const JacobiResidual* bound_in, bool shared, cudaStream_t stream);
bool shared_solve_fits(uint32_t n_cells);  // on the current device (double: up to ~4000 cells on an H100)
void prepare_shared_solve(uint32_t n_cells);

// fluid_cell_gradient of every cell (grad p of f.p).
void launch_fluid_gradient(const FluidGrid& g, const FluidView& f, cudaStream_t stream);

// Per grain: ff = grain_fluid_force; out = ff; v.f += ff.
void launch_fluid_forces(const GrainView& v, const FluidGrid& g, const FluidParams& fp, const FluidView& f,
                         Vec3 gravity, Real* out_x, Real* out_y, Real* out_z, cudaStream_t stream);

}  // namespace tillsim::gpu
