#include <cub/block/block_reduce.cuh>

#include "cuda_check.cuh"
#include "fluid_kernels.cuh"

namespace tillsim::gpu {
namespace {

struct CombineResidual {
  __device__ JacobiResidual operator()(const JacobiResidual& a, const JacobiResidual& b) const {
    return jacobi_residual_combine(a, b);
  }
};
using ResidualReduce = cub::BlockReduce<JacobiResidual, kFluidBlock>;

__global__ void fluid_begin_kernel(FluidGrid g, FluidParams fp, const DeviceScalars* sc, FluidScalars* fs,
                                   Real t_ahead) {
  FluidScalars s{};
  s.face = fluid_drained_face(g, sc->top);
  s.p_top = fluid_p_top(fp, clock_step(sc->t, t_ahead));
  s.residual = 0;
  s.done = 0;
  s.iterations = 0;
  *fs = s;
}

// One warp per fluid cell (kPorosityLanes == 32): lane l sums part l, lane 0 adds the parts in
// lane order (the CPU's order in fluid_cell_porosity) and stores the cell.
static_assert(kPorosityLanes == 32, "the porosity kernel gives each fluid cell one warp");
__global__ void fluid_porosity_kernel(GrainView v, CellGrid cg, FluidGrid g, FluidParams fp, FluidView f, Real dt_f,
                                      int32_t first) {
  const uint32_t c = (blockIdx.x * blockDim.x + threadIdx.x) / 32u;
  const int32_t lane = int32_t(threadIdx.x & 31u);
  if (c >= f.n_cells) return;  // whole warps: c is the same for the 32 lanes
  const PorosityPart mine = fluid_cell_porosity_part(c, lane, v, cg, g);
  PorosityPart sum;
  for (int32_t l = 0; l < 32; ++l) {
    PorosityPart p;
    p.vs = __shfl_sync(0xffffffffu, mine.vs, l);
    p.mv.x = __shfl_sync(0xffffffffu, mine.mv.x, l);
    p.mv.y = __shfl_sync(0xffffffffu, mine.mv.y, l);
    p.mv.z = __shfl_sync(0xffffffffu, mine.mv.z, l);
    sum = porosity_part_add(sum, p);
  }
  if (lane == 0) fluid_cell_porosity_store(c, sum, g, fp, f, dt_f, first);
}

// Each thread reads and writes only its own cell of p: no ordering between cells is needed (the
// rows read k and phi of the neighbours, written by the porosity kernel before).
__global__ void __launch_bounds__(kFluidBlock) fluid_prepare_kernel(FluidGrid g, FluidParams fp, FluidView f, Real dt_f,
                                                                    const FluidScalars* fs, JacobiResidual* block_out) {
  const uint32_t c = blockIdx.x * blockDim.x + threadIdx.x;
  JacobiResidual r{};
  if (c < f.n_cells) r.max_dp = darcy_prepare_cell(c, g, fp, f, dt_f, fs->face, fs->p_top);
  __shared__ typename ResidualReduce::TempStorage temp;
  const JacobiResidual b = ResidualReduce(temp).Reduce(r, CombineResidual{});
  if (threadIdx.x == 0) block_out[blockIdx.x] = b;
}

__global__ void fluid_dirichlet_kernel(FluidGrid g, FluidView f, const FluidScalars* fs) {
  const uint32_t c = blockIdx.x * blockDim.x + threadIdx.x;
  if (c >= f.n_cells) return;
  const uint64_t first_dirichlet = uint64_t(fs->face.layer) * uint64_t(g.nx) * uint64_t(g.ny);
  if (uint64_t(c) >= first_dirichlet) f.p[c] = fs->p_top;
}

__global__ void __launch_bounds__(kFluidBlock)
    chebyshev_begin_kernel(const JacobiResidual* block_in, uint32_t n_blocks, FluidScalars* fs) {
  JacobiResidual r{};
  for (uint32_t b = threadIdx.x; b < n_blocks; b += blockDim.x) r = jacobi_residual_combine(r, block_in[b]);
  __shared__ typename ResidualReduce::TempStorage temp;
  const JacobiResidual all = ResidualReduce(temp).Reduce(r, CombineResidual{});
  if (threadIdx.x == 0) {
    fs->rho2 = JacobiSchedule::chebyshev_rho2(all);  // max is exact: the CPU's value bit for bit
    fs->omega[1] = JacobiSchedule::first_omega();
  }
}

// The sweep's part of the schedule (update, next_omega) with sched.chebyshev = Cheb, a
// compile-time constant; the host picks the checked sweeps and the check kernel stops.
template <bool Check, bool Cheb>
__global__ void __launch_bounds__(kFluidBlock)
    jacobi_sweep_kernel(FluidGrid g, FluidView f, FluidScalars* fs, int32_t it, JacobiResidual* block_out) {
  if (fs->done) return;  // the same value for every thread: whole blocks leave together
  const uint32_t c = blockIdx.x * blockDim.x + threadIdx.x;
  JacobiSchedule sched;
  sched.chebyshev = Cheb;
  JacobiResidual r{};
  Real omega = JacobiSchedule::first_omega();
  if (Cheb) {
    omega = fs->omega[it & 1];
    // The other slot is read by the next sweep only (a later kernel): no race with this one's reads.
    if (blockIdx.x == 0 && threadIdx.x == 0) fs->omega[(it + 1) & 1] = sched.next_omega(it, fs->rho2, omega);
  }
  if (c < f.n_cells) {
    const Real pn = sched.update(darcy_jacobi_update(c, g, f, fs->face.layer, fs->p_top), f.p_next[c], omega, it);
    if (Check) r = jacobi_cell_residual(pn, f.p[c]);
    f.p_next[c] = pn;
  }
  if (Check) {
    __shared__ typename ResidualReduce::TempStorage temp;
    const JacobiResidual b = ResidualReduce(temp).Reduce(r, CombineResidual{});
    if (threadIdx.x == 0) block_out[blockIdx.x] = b;
  }
}

__global__ void __launch_bounds__(kFluidBlock) jacobi_check_kernel(const JacobiResidual* block_in, uint32_t n_blocks,
                                                                   FluidScalars* fs, JacobiSchedule sched, int32_t it) {
  if (fs->done) return;
  JacobiResidual r{};
  for (uint32_t b = threadIdx.x; b < n_blocks; b += blockDim.x) r = jacobi_residual_combine(r, block_in[b]);
  __shared__ typename ResidualReduce::TempStorage temp;
  const JacobiResidual all = ResidualReduce(temp).Reduce(r, CombineResidual{});
  if (threadIdx.x == 0) {
    const Real residual = jacobi_scaled_residual(all);
    fs->residual = residual;
    fs->iterations = it;
    if (sched.converged(residual)) fs->done = 1;
  }
}

using BlockSolveReduce = cub::BlockReduce<JacobiResidual, kBlockSolveThreads>;

// The arrays the sweeps read and write (p, p_next, b, face_x, face_y, face_z, inv_diag), in the order of
// their shared-memory copies in the Shared variant.
constexpr int kSharedSolveArrays = 7;

// Shared: the kernel first copies those arrays into dynamic shared memory (kSharedSolveArrays x
// n_cells Reals), sweeps there (the same darcy_jacobi_update / chebyshev_update on a FluidView whose
// pointers are the copies: the same arithmetic, so the same bits) and writes p and p_next back at
// the end, each to the global array it mirrors (the p/p_next swaps are mirrored too), so the
// global state afterwards is the global variant's.
template <bool Cheb, bool Shared>
__global__ void __launch_bounds__(kBlockSolveThreads)
    jacobi_solve_block_kernel(FluidGrid g, FluidParams fp, FluidView f, FluidScalars* fs,
                              const JacobiResidual* bound_in, uint32_t n_bound) {
  __shared__ typename BlockSolveReduce::TempStorage temp;
  __shared__ int32_t stop;
  __shared__ Real rho2_shared;
  extern __shared__ __align__(16) unsigned char solve_smem[];
  const int32_t k_top = fs->face.layer;
  const Real p_top = fs->p_top;
  const uint32_t n = f.n_cells;
  FluidView w = f;  // the arrays the sweeps use: f's, or their shared-memory copies
  if (Shared) {
    Real* sm = reinterpret_cast<Real*>(solve_smem);
    Real* const from[kSharedSolveArrays] = {f.p, f.p_next, f.b, f.face_x, f.face_y, f.face_z, f.inv_diag};
    for (int q = 0; q < kSharedSolveArrays; ++q)  // (p_next too: sweep 1's chebyshev_update reads it, unused)
      for (uint32_t c = threadIdx.x; c < n; c += kBlockSolveThreads) sm[q * n + c] = from[q][c];
    w.p = sm, w.p_next = sm + n, w.b = sm + 2 * n, w.face_x = sm + 3 * n, w.face_y = sm + 4 * n, w.face_z = sm + 5 * n;
    w.inv_diag = sm + 6 * n;
    // (the copies are visible to the block at the first __syncthreads below, before any sweep)
  }
  Real rho2 = 0;
  if (Cheb) {
    // The Chebyshev bound from the prepare kernel's block maxima (as launch_chebyshev_begin).
    JacobiResidual b{};
    for (uint32_t q = threadIdx.x; q < n_bound; q += kBlockSolveThreads) b = jacobi_residual_combine(b, bound_in[q]);
    const JacobiResidual all = BlockSolveReduce(temp).Reduce(b, CombineResidual{});
    if (threadIdx.x == 0) {
      rho2_shared = JacobiSchedule::chebyshev_rho2(all);
      fs->rho2 = rho2_shared;
    }
  }
  __syncthreads();  // the bound, and the shared copies, before the first sweep
  if (Cheb) rho2 = rho2_shared;
  JacobiSchedule sched = JacobiSchedule::of(fp);
  sched.chebyshev = Cheb;  // (fp.solver's value, as a compile-time constant)
  Real omega = JacobiSchedule::first_omega();
  Real* cur = w.p;
  Real* nxt = w.p_next;
  for (int32_t it = 1; it <= sched.max_iter; ++it) {
    const bool check = sched.is_check(it);
    FluidView v = w;
    v.p = cur, v.p_next = nxt;
    JacobiResidual r{};
    for (uint32_t c = threadIdx.x; c < n; c += kBlockSolveThreads) {
      const Real pn = sched.update(darcy_jacobi_update(c, g, v, k_top, p_top), nxt[c], omega, it);
      if (check) r = jacobi_residual_combine(r, jacobi_cell_residual(pn, cur[c]));
      nxt[c] = pn;
    }
    omega = sched.next_omega(it, rho2, omega);
    __syncthreads();  // this sweep's writes are visible to the whole block before the next reads them
    if (check) {
      const JacobiResidual all = BlockSolveReduce(temp).Reduce(r, CombineResidual{});
      if (threadIdx.x == 0) {
        const Real residual = jacobi_scaled_residual(all);
        fs->residual = residual;
        fs->iterations = it;
        stop = sched.converged(residual) ? 1 : 0;
        if (stop) fs->done = 1;
      }
      __syncthreads();
      if (stop) break;
    }
    Real* t = cur;
    cur = nxt, nxt = t;
  }
  if (Shared) {  // (every thread's last writes are behind the loop's last __syncthreads)
    for (uint32_t c = threadIdx.x; c < n; c += kBlockSolveThreads) {
      f.p[c] = w.p[c];
      f.p_next[c] = w.p_next[c];
    }
  }
}

template <bool Cheb>
void set_shared_solve_bytes(size_t bytes) {
  TILLSIM_CUDA_CHECK(cudaFuncSetAttribute(jacobi_solve_block_kernel<Cheb, true>,
                                          cudaFuncAttributeMaxDynamicSharedMemorySize, int(bytes)));
}

__global__ void fluid_gradient_kernel(FluidGrid g, FluidView f) {
  const uint32_t c = blockIdx.x * blockDim.x + threadIdx.x;
  if (c >= f.n_cells) return;
  fluid_cell_gradient(c, g, f);
}

__global__ void fluid_force_kernel(GrainView v, FluidGrid g, FluidParams fp, FluidView f, Vec3 gravity, Real* out_x,
                                   Real* out_y, Real* out_z) {
  const uint32_t s = blockIdx.x * blockDim.x + threadIdx.x;
  if (s >= v.n) return;
  const Vec3 ff = grain_fluid_force(s, v, g, fp, f, gravity);
  out_x[s] = ff.x, out_y[s] = ff.y, out_z[s] = ff.z;
  v.fx[s] += ff.x;
  v.fy[s] += ff.y;
  v.fz[s] += ff.z;
}

}  // namespace

void launch_fluid_begin(const FluidGrid& g, const FluidParams& fp, const DeviceScalars* sc, FluidScalars* fs,
                        Real t_ahead, cudaStream_t stream) {
  fluid_begin_kernel<<<1, 1, 0, stream>>>(g, fp, sc, fs, t_ahead);
  TILLSIM_CUDA_CHECK_LAUNCH("fluid_begin_kernel");
}

void launch_fluid_porosity(const GrainView& v, const CellGrid& cg, const FluidGrid& g, const FluidParams& fp,
                           const FluidView& f, Real dt_f, int32_t first, cudaStream_t stream) {
  if (f.n_cells == 0) return;
  const uint64_t threads = uint64_t(f.n_cells) * 32u;
  fluid_porosity_kernel<<<uint32_t((threads + kFluidBlock - 1) / kFluidBlock), kFluidBlock, 0, stream>>>(
      v, cg, g, fp, f, dt_f, first);
  TILLSIM_CUDA_CHECK_LAUNCH("fluid_porosity_kernel");
}

void launch_fluid_prepare(const FluidGrid& g, const FluidParams& fp, const FluidView& f, Real dt_f,
                          const FluidScalars* fs, JacobiResidual* block_out, cudaStream_t stream) {
  if (f.n_cells == 0) return;
  fluid_prepare_kernel<<<fluid_blocks(f.n_cells), kFluidBlock, 0, stream>>>(g, fp, f, dt_f, fs, block_out);
  TILLSIM_CUDA_CHECK_LAUNCH("fluid_prepare_kernel");
}

void launch_fluid_dirichlet(const FluidGrid& g, const FluidView& f, const FluidScalars* fs, cudaStream_t stream) {
  if (f.n_cells == 0) return;
  fluid_dirichlet_kernel<<<fluid_blocks(f.n_cells), kFluidBlock, 0, stream>>>(g, f, fs);
  TILLSIM_CUDA_CHECK_LAUNCH("fluid_dirichlet_kernel");
}

void launch_chebyshev_begin(const JacobiResidual* block_in, uint32_t n_blocks, FluidScalars* fs, cudaStream_t stream) {
  chebyshev_begin_kernel<<<1, kFluidBlock, 0, stream>>>(block_in, n_blocks, fs);
  TILLSIM_CUDA_CHECK_LAUNCH("chebyshev_begin_kernel");
}

void launch_jacobi_sweep(const FluidGrid& g, const FluidParams& fp, const FluidView& f, FluidScalars* fs, bool check,
                         int32_t it, JacobiResidual* block_out, cudaStream_t stream) {
  if (f.n_cells == 0) return;
  const uint32_t blocks = fluid_blocks(f.n_cells);
  const bool cheb = JacobiSchedule::of(fp).chebyshev;
  if (check && cheb)
    jacobi_sweep_kernel<true, true><<<blocks, kFluidBlock, 0, stream>>>(g, f, fs, it, block_out);
  else if (check)
    jacobi_sweep_kernel<true, false><<<blocks, kFluidBlock, 0, stream>>>(g, f, fs, it, block_out);
  else if (cheb)
    jacobi_sweep_kernel<false, true><<<blocks, kFluidBlock, 0, stream>>>(g, f, fs, it, block_out);
  else
    jacobi_sweep_kernel<false, false><<<blocks, kFluidBlock, 0, stream>>>(g, f, fs, it, block_out);
  TILLSIM_CUDA_CHECK_LAUNCH("jacobi_sweep_kernel");
}

void launch_jacobi_check(const JacobiResidual* block_in, uint32_t n_blocks, FluidScalars* fs,
                         const JacobiSchedule& sched, int32_t it, cudaStream_t stream) {
  jacobi_check_kernel<<<1, kFluidBlock, 0, stream>>>(block_in, n_blocks, fs, sched, it);
  TILLSIM_CUDA_CHECK_LAUNCH("jacobi_check_kernel");
}

size_t shared_solve_bytes(uint32_t n_cells) { return size_t(kSharedSolveArrays) * n_cells * sizeof(Real); }

bool shared_solve_fits(uint32_t n_cells) {
  int dev = 0, optin = 0;
  TILLSIM_CUDA_CHECK(cudaGetDevice(&dev));
  TILLSIM_CUDA_CHECK(cudaDeviceGetAttribute(&optin, cudaDevAttrMaxSharedMemoryPerBlockOptin, dev));
  cudaFuncAttributes a{};
  TILLSIM_CUDA_CHECK(cudaFuncGetAttributes(&a, jacobi_solve_block_kernel<true, true>));
  return n_cells <= kBlockSolveMaxCells && a.sharedSizeBytes + shared_solve_bytes(n_cells) <= size_t(optin);
}

void prepare_shared_solve(uint32_t n_cells) {
  set_shared_solve_bytes<true>(shared_solve_bytes(n_cells));
  set_shared_solve_bytes<false>(shared_solve_bytes(n_cells));
}

void launch_jacobi_solve_block(const FluidGrid& g, const FluidParams& fp, const FluidView& f, FluidScalars* fs,
                               const JacobiResidual* bound_in, bool shared, cudaStream_t stream) {
  if (f.n_cells == 0) return;
  const uint32_t nb = fluid_blocks(f.n_cells);
  const bool cheb = JacobiSchedule::of(fp).chebyshev;
  const size_t sb = shared ? shared_solve_bytes(f.n_cells) : 0;
  if (cheb && shared)
    jacobi_solve_block_kernel<true, true><<<1, kBlockSolveThreads, sb, stream>>>(g, fp, f, fs, bound_in, nb);
  else if (cheb)
    jacobi_solve_block_kernel<true, false><<<1, kBlockSolveThreads, 0, stream>>>(g, fp, f, fs, bound_in, nb);
  else if (shared)
    jacobi_solve_block_kernel<false, true><<<1, kBlockSolveThreads, sb, stream>>>(g, fp, f, fs, bound_in, nb);
  else
    jacobi_solve_block_kernel<false, false><<<1, kBlockSolveThreads, 0, stream>>>(g, fp, f, fs, bound_in, nb);
  TILLSIM_CUDA_CHECK_LAUNCH("jacobi_solve_block_kernel");
}

void launch_fluid_gradient(const FluidGrid& g, const FluidView& f, cudaStream_t stream) {
  if (f.n_cells == 0) return;
  fluid_gradient_kernel<<<fluid_blocks(f.n_cells), kFluidBlock, 0, stream>>>(g, f);
  TILLSIM_CUDA_CHECK_LAUNCH("fluid_gradient_kernel");
}

void launch_fluid_forces(const GrainView& v, const FluidGrid& g, const FluidParams& fp, const FluidView& f,
                         Vec3 gravity, Real* out_x, Real* out_y, Real* out_z, cudaStream_t stream) {
  if (v.n == 0) return;
  fluid_force_kernel<<<fluid_blocks(v.n), kFluidBlock, 0, stream>>>(v, g, fp, f, gravity, out_x, out_y, out_z);
  TILLSIM_CUDA_CHECK_LAUNCH("fluid_force_kernel");
}

}  // namespace tillsim::gpu
