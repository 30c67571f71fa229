#include <algorithm>
#include <string>
#include <vector>

#include "fluid_stage.cuh"
#include "tillsim/error.h"
#include "tillsim/fluid.h"

namespace tillsim::gpu {

FluidStage::~FluidStage() {
  if (host_scalars_) cudaFreeHost(host_scalars_);
}

FluidView FluidStage::view() const {
  FluidView f;
  f.n_cells = grid_.n_cells();
  f.p = cell_[kP0 + pcur_].data(), f.p_next = cell_[kP0 + (1 - pcur_)].data(), f.p_old = cell_[kPOld].data();
  f.phi = cell_[kPhi].data(), f.dphi_dt = cell_[kDphi].data(), f.k = cell_[kK].data();
  f.vx = cell_[kVX].data(), f.vy = cell_[kVY].data(), f.vz = cell_[kVZ].data();
  f.src = cell_[kSrc].data();
  f.gx = cell_[kGX].data(), f.gy = cell_[kGY].data(), f.gz = cell_[kGZ].data();
  f.face_x = cell_[kFaceX].data(), f.face_y = cell_[kFaceY].data(), f.face_z = cell_[kFaceZ].data();
  f.b = cell_[kB].data(), f.inv_diag = cell_[kInvDiag].data();
  return f;
}

uint64_t FluidStage::bytes_for(uint32_t n_grains, uint64_t n_cells) {
  if (n_cells == 0) return 0;
  return uint64_t(kCellArrays) * n_cells * sizeof(Real) + 3 * uint64_t(n_grains) * sizeof(Real) +
         uint64_t(fluid_blocks(uint32_t(n_cells))) * sizeof(JacobiResidual) + sizeof(FluidScalars);
}

uint64_t FluidStage::bytes() const {
  uint64_t b = block_res_.bytes() + scalars_.bytes();
  for (const auto& a : cell_) b += a.bytes();
  for (const auto& a : ff_) b += a.bytes();
  return b;
}

void FluidStage::fill_status(BackendStatus& st) const { log_.fill(st); }

// The one-block solve for small grids, with the grid in shared memory where it fits (Auto: shared,
// else block, else sweeps).
void FluidStage::choose_solve(size_t nc) {
  using FluidSolve = BackendOptions::FluidSolve;
  const bool fits = shared_solve_fits(uint32_t(nc));
  const bool small = nc <= kBlockSolveMaxCells;
  block_solve_ = solve_ == FluidSolve::Block || solve_ == FluidSolve::Shared || (solve_ == FluidSolve::Auto && small);
  shared_solve_ = solve_ == FluidSolve::Shared || (solve_ == FluidSolve::Auto && fits);
  if (solve_ == FluidSolve::Block && !small)
    throw RunError("--fluid-solve block: the fluid grid has " + std::to_string(nc) +
                   " cells, more than the one-block solve's " + std::to_string(kBlockSolveMaxCells));
  if (solve_ == FluidSolve::Shared && !fits)
    throw RunError("--fluid-solve shared: the fluid grid's " + std::to_string(nc) +
                   " cells do not fit one block's shared memory on this device: use block or sweeps");
  if (shared_solve_) prepare_shared_solve(uint32_t(nc));
}

void FluidStage::upload(const State& s, const CellGrid& cg, const GrainView& v, const DeviceScalars* sc,
                        cudaStream_t stream) {
  params_ = s.params;
  cgrid_ = cg;
  n_grains_ = uint32_t(s.grains.size());
  step_ = s.time.step;
  pcur_ = 0;
  log_.reset(s.fluid.unconverged);
  batch_hint_ = 0;
  on_ = params_.fluid.enabled != 0;
  if (!on_) {
    for (auto& a : cell_) a.release();
    for (auto& a : ff_) a.release();
    block_res_.release();
    scalars_.release();
    return;
  }
  const FluidParams& fp = params_.fluid;
  grid_ = make_fluid_grid(params_);
  const size_t nc = grid_.n_cells();
  choose_solve(nc);
  for (auto& a : cell_) a.allocate(nc);
  for (auto& a : ff_) a.allocate(n_grains_);
  block_res_.allocate(fluid_blocks(uint32_t(nc)));
  scalars_.allocate(1);
  if (!host_scalars_) {
    void* h = nullptr;
    TILLSIM_CUDA_CHECK(cudaMallocHost(&h, sizeof(FluidScalars)));
    host_scalars_ = static_cast<FluidScalars*>(h);
  }

  // The same host arrays as CpuBackend::upload.
  const FluidArrays staged = stage_fluid_arrays(s, grid_);
  cell_[kP0].copy_from_host(staged.p.data(), nc, stream);
  cell_[kPhi].copy_from_host(staged.phi.data(), nc, stream);
  cell_[kDphi].copy_from_host(staged.dphi_dt.data(), nc, stream);
  cell_[kK].copy_from_host(staged.k.data(), nc, stream);
  cell_[kVX].copy_from_host(staged.vx.data(), nc, stream);
  cell_[kVY].copy_from_host(staged.vy.data(), nc, stream);
  cell_[kVZ].copy_from_host(staged.vz.data(), nc, stream);
  for (int a : {int(kP1), int(kPOld), int(kSrc), int(kGX), int(kGY), int(kGZ), int(kFaceX), int(kFaceY), int(kFaceZ),
                int(kB), int(kInvDiag)})
    if (nc) TILLSIM_CUDA_CHECK(cudaMemsetAsync(cell_[a].data(), 0, nc * sizeof(Real), stream));
  // Per-grain fluid force: slot == id after the upload of the grains (id order).
  const std::vector<Real>* fsrc[3] = {&s.fluid.grain_fx, &s.fluid.grain_fy, &s.fluid.grain_fz};
  for (int d = 0; d < 3; ++d) {
    if (fsrc[d]->size() == n_grains_)
      ff_[d].copy_from_host(fsrc[d]->data(), n_grains_, stream);
    else if (n_grains_)
      TILLSIM_CUDA_CHECK(cudaMemsetAsync(ff_[d].data(), 0, size_t(n_grains_) * sizeof(Real), stream));
  }

  if (s.time.step == 0) {
    // Dirichlet layers take p_top(t) now; the porosity of the initial packing (no dphi/dt yet);
    // the fluid force joins F(0).
    launch_fluid_begin(grid_, fp, sc, scalars_.data(), Real(0), stream);
    launch_fluid_dirichlet(grid_, view(), scalars_.data(), stream);
    if (!fp.fixed_porosity) launch_fluid_porosity(v, cgrid_, grid_, fp, view(), Real(fp.n_dem) * params_.dt, 1, stream);
    gradients(stream);
    forces(v, stream);
  } else {
    gradients(stream);  // a function of p alone: the same bits as after the solve that wrote p
  }
  // The staging vectors die here.
  TILLSIM_CUDA_CHECK(cudaStreamSynchronize(stream));
}

void FluidStage::after_contacts(const GrainView& v, const DeviceScalars* sc, cudaStream_t stream, cudaEvent_t* marks) {
  auto mark = [&](int m) {
    if (marks) TILLSIM_CUDA_CHECK(cudaEventRecord(marks[m], stream));
  };
  ++step_;
  const bool fluid_step = step_ % params_.fluid.n_dem == 0;
  if (fluid_step && !params_.fluid.fixed_porosity)
    launch_fluid_porosity(v, cgrid_, grid_, params_.fluid, view(), Real(params_.fluid.n_dem) * params_.dt, 0, stream);
  mark(0);
  if (fluid_step) solve(sc, stream);
  mark(1);
  forces(v, stream);
  mark(2);
}

void FluidStage::forces(const GrainView& v, cudaStream_t stream) {
  launch_fluid_forces(v, grid_, params_.fluid, view(), params_.gravity, ff_[0].data(), ff_[1].data(), ff_[2].data(),
                      stream);
}

void FluidStage::solve(const DeviceScalars* sc, cudaStream_t stream) {
  const FluidParams fp = params_.fluid;
  const Real dt_f = Real(fp.n_dem) * params_.dt;
  FluidScalars* fs = scalars_.data();
  // The device clock is advanced by the next step's first kernel: this step ends at sc->t + dt.
  launch_fluid_begin(grid_, fp, sc, fs, params_.dt, stream);
  launch_fluid_prepare(grid_, fp, view(), dt_f, fs, block_res_.data(), stream);
  FluidScalars r{};
  if (block_solve_) {
    // Small grid: the Chebyshev bound and every sweep of the step in one launch (bit-identical
    // to solve_in_batches).
    launch_jacobi_solve_block(grid_, fp, view(), fs, block_res_.data(), shared_solve_, stream);
    r = read_scalars(stream);
  } else {
    if (JacobiSchedule::of(fp).chebyshev)
      launch_chebyshev_begin(block_res_.data(), fluid_blocks(grid_.n_cells()), fs, stream);
    r = solve_in_batches(stream);
  }
  // Sweeps run: r.iterations (the converged check, else max_iter, whose sweep is always checked).
  if (JacobiSchedule::result_buffer(r.iterations) != 0) pcur_ = 1 - pcur_;
  batch_hint_ = r.iterations;
  log_.record(r.done, r.iterations, r.residual, step_, fp);
  gradients(stream);
}

FluidScalars FluidStage::solve_in_batches(cudaStream_t stream) {
  const FluidParams& fp = params_.fluid;
  FluidScalars* fs = scalars_.data();
  const uint32_t nb = fluid_blocks(grid_.n_cells());
  const JacobiSchedule sched = JacobiSchedule::of(fp);
  const int64_t max_iter = sched.max_iter;
  const int64_t every = kJacobiCheckEvery;
  auto round_up = [&](int64_t n) { return (n + every - 1) / every * every; };
  // Batches end on checked sweeps. The first is as long as the last step's iteration; if that is
  // not enough, the step is probably close: add batches of an eighth of it, doubling.
  int64_t batch = std::max<int64_t>(every, round_up(batch_hint_));
  int64_t more = std::max<int64_t>(4 * every, round_up(batch / 8));
  FluidScalars r{};
  int64_t it = 0;
  while (it < max_iter) {
    const int64_t end = std::min(max_iter, round_up(it + batch));
    for (; it < end;) {
      ++it;
      const bool check = sched.is_check(int32_t(it));
      FluidView f = view();
      if (JacobiSchedule::read_buffer(int32_t(it)) != 0) std::swap(f.p, f.p_next);
      launch_jacobi_sweep(grid_, fp, f, fs, check, int32_t(it), block_res_.data(), stream);
      if (check) launch_jacobi_check(block_res_.data(), nb, fs, sched, int32_t(it), stream);
    }
    r = read_scalars(stream);
    if (r.done) break;
    batch = more;
    more = std::min<int64_t>(2 * more, 1 << 14);
  }
  return r;
}

FluidScalars FluidStage::read_scalars(cudaStream_t stream) {
  TILLSIM_CUDA_CHECK(
      cudaMemcpyAsync(host_scalars_, scalars_.data(), sizeof(FluidScalars), cudaMemcpyDeviceToHost, stream));
  TILLSIM_CUDA_CHECK(cudaStreamSynchronize(stream));
  return *host_scalars_;
}

void FluidStage::download(State& s, const uint32_t* ids, cudaStream_t stream) {
  if (!on_) return;
  const size_t nc = grid_.n_cells();
  FluidState& f = s.fluid;
  std::vector<Real>* dst[7] = {&f.p, &f.phi, &f.dphi_dt, &f.k, &f.vx, &f.vy, &f.vz};
  const int src[7] = {kP0 + pcur_, kPhi, kDphi, kK, kVX, kVY, kVZ};
  for (int a = 0; a < 7; ++a) {
    dst[a]->resize(nc);
    cell_[src[a]].copy_to_host(dst[a]->data(), nc, stream);
  }
  std::vector<Real> ff[3];
  for (int d = 0; d < 3; ++d) {
    ff[d].resize(n_grains_);
    ff_[d].copy_to_host(ff[d].data(), n_grains_, stream);
  }
  TILLSIM_CUDA_CHECK(cudaStreamSynchronize(stream));
  f.unconverged = log_.unconverged_run;
  f.grain_fx.assign(n_grains_, 0), f.grain_fy.assign(n_grains_, 0), f.grain_fz.assign(n_grains_, 0);
  for (uint32_t sl = 0; sl < n_grains_; ++sl) {
    const uint32_t i = ids[sl];
    f.grain_fx[i] = ff[0][sl], f.grain_fy[i] = ff[1][sl], f.grain_fz[i] = ff[2][sl];
  }
}

}  // namespace tillsim::gpu
