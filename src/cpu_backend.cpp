#include "cpu_backend.h"

#include <algorithm>
#include <cstdint>
#include <sstream>
#include <utility>

#include "host_jacobi.h"
#include "tillsim/error.h"
#include "tillsim/fluid.h"
#include "tillsim/limits.h"
#include "tillsim/physics/clock.h"
#include "tillsim/physics/contact_gather.h"
#include "tillsim/physics/walls.h"

#if defined(_OPENMP)
#include <omp.h>
#endif

namespace tillsim {

OmpThreadScope::OmpThreadScope(int threads) {
#if defined(_OPENMP)
  if (threads <= 0) return;
  saved_ = omp_get_max_threads();
  omp_set_num_threads(threads);
#else
  (void)threads;
#endif
}

OmpThreadScope::~OmpThreadScope() {
#if defined(_OPENMP)
  if (saved_ > 0) omp_set_num_threads(saved_);
#endif
}

std::string CpuBackend::description() const {
  const OmpThreadScope scope(threads_);
  std::ostringstream m;
  int threads = 1;
#if defined(_OPENMP)
  threads = omp_get_max_threads();
#endif
  m << threads << " OpenMP thread" << (threads == 1 ? "" : "s");
  if (verlet_) m << ", Verlet list with a skin of " << skin_ << " of the largest diameter";
  return m.str();
}

void CpuBackend::upload(const State& s) {
  const OmpThreadScope scope(threads_);
  BackendOptions o;  // the list counts in the memory the backend needs
  o.neighbour_list = verlet_ ? BackendOptions::NeighbourList::Verlet : BackendOptions::NeighbourList::Cells;
  o.skin = skin_;
  check_cpu_memory(s, available_host_memory(memory_limit_bytes_),
                   o);  // before allocating (RunError with the grains that fit)
  params_ = s.params;
  t_ = s.time.t;
  step_ = s.time.step;
  g_.load(s);
  since_compact_ = 0;
  const Real r_max = largest_radius(s);
  list_valid_ = false;
  pairs_.history_in_list = false;
  list_builds_ = 0;
  half_skin_ = verlet_ ? Real(skin_) * r_max : Real(0);  // m
  grid_ = make_contact_grid(params_, r_max, verlet_, skin_);
  g_.cell_start.assign(grid_.n_cells(), 0);
  g_.cell_end.assign(grid_.n_cells(), 0);
  if (step_ == 0) {
    // A fresh input has no forces yet: evaluate them at t = 0 with no tangential increment, so
    // the first half kick uses F(0) (velocity Verlet) and new contacts start with zero history.
    prepare_contacts(true);
    compute_contacts(Real(0));
  }
  // Otherwise forces, torques, wall force and history come from the file (exact restart); the
  // first step sorts the grains.

  // Fluid grid: arrays from the file, or p = p_top(t) and the porosity of the grains at step 0.
  fluid_on_ = params_.fluid.enabled != 0;
  fluid_log_.reset(s.fluid.unconverged, fluid_on_ ? fluid_numbers(s).round_off_floor : Real(0));
  if (!fluid_on_) return;
  const FluidParams& fp = params_.fluid;
  fgrid_ = make_fluid_grid(params_);
  const size_t nc = fgrid_.n_cells();
  FluidArrays staged = stage_fluid_arrays(s, fgrid_);
  cells_.take(std::move(staged), nc);
  const uint32_t n = g_.size();
  auto grain = [&](const std::vector<Real>& src, std::vector<Real>& dst) {
    if (src.size() == n)
      dst = src;  // slot == id after load
    else
      dst.assign(n, 0);
  };
  grain(s.fluid.grain_fx, ffx_);
  grain(s.fluid.grain_fy, ffy_);
  grain(s.fluid.grain_fz, ffz_);
  if (step_ == 0) {
    // Dirichlet layers take p_top(t) now; the porosity of the initial packing (no dphi/dt yet);
    // the fluid force joins F(0).
    const int32_t k_top = fluid_top_layer(fgrid_, params_.top);
    const Real pt = fluid_p_top(fp, t_);
    for (size_t c = size_t(k_top) * size_t(fgrid_.nx) * size_t(fgrid_.ny); c < nc; ++c) cells_.p[c] = pt;
    if (!fp.fixed_porosity) fluid_grain_to_grid(true);
    fluid_gradients();
    fluid_forces();
  } else {
    fluid_gradients();  // a function of p alone: the same bits as after the solve that wrote p
  }
}

FluidView CpuBackend::fluid_view() { return cells_.view(fgrid_.n_cells()); }

void CpuBackend::fluid_grain_to_grid(bool first) {
  const GrainView v = g_.view();
  const FluidView f = fluid_view();
  const FluidGrid fg = fgrid_;
  const CellGrid cg = grid_;
  const FluidParams fp = params_.fluid;
  const Real dt_f = Real(fp.n_dem) * params_.dt;
  const int32_t fst = first ? 1 : 0;
  // Each cell gathers the grains of its contact cells (~ grains per cell x 27 of work): parallel
  // even on small grids, unlike the cheap per-cell loops below.
#pragma omp parallel for schedule(dynamic, 16)
  for (int64_t c = 0; c < int64_t(f.n_cells); ++c) fluid_cell_porosity(uint32_t(c), v, cg, fg, fp, f, dt_f, fst);
}

void CpuBackend::fluid_gradients() {
  const FluidView f = fluid_view();
  const FluidGrid fg = fgrid_;
  HostCells{f.n_cells}.for_each([&](uint32_t c) { fluid_cell_gradient(c, fg, f); });
}

void CpuBackend::fluid_solve() {
  const FluidParams fp = params_.fluid;
  const FluidGrid fg = fgrid_;
  const Real dt_f = Real(fp.n_dem) * params_.dt;
  const DrainedFace face = fluid_drained_face(fg, params_.top);
  const int32_t k_top = face.layer;
  const Real pt = fluid_p_top(fp, t_);
  const JacobiSchedule sched = JacobiSchedule::of(fp);
  // Chebyshev: rho^2 of the bound of J's spectrum.
  Real rho2 = 0;
  {
    // Source, p_old, the rows of this step and the Dirichlet layers (darcy_prepare_cell); the max
    // of the rows' Jacobi ratios bounds J's spectrum (the device reduces it the same way).
    const FluidView f = fluid_view();
    const JacobiResidual rho = HostCells{f.n_cells}.max_over([&](uint32_t c) {  // max_dp holds the bound
      return JacobiResidual{darcy_prepare_cell(c, fg, fp, f, dt_f, face, pt), 0};
    });
    rho2 = JacobiSchedule::chebyshev_rho2(rho);
  }
  const JacobiOutcome out = host_jacobi_sweeps(
      sched, rho2, fg, k_top, pt, HostCells{fg.n_cells()}, cells_, fg.n_cells(), [](JacobiResidual r) { return r; },
      [] {});
  fluid_log_.record(out.converged, out.sweeps, out.residual, step_, fp);
  fluid_gradients();
}

void CpuBackend::fluid_forces() {
  const GrainView v = g_.view();
  const FluidView f = fluid_view();
  const FluidGrid fg = fgrid_;
  const FluidParams fp = params_.fluid;
  const Vec3 grav = params_.gravity;
  ffx_.resize(v.n), ffy_.resize(v.n), ffz_.resize(v.n);
  Real *fx = ffx_.data(), *fy = ffy_.data(), *fz = ffz_.data();
#pragma omp parallel for schedule(static)
  for (int64_t s = 0; s < int64_t(v.n); ++s) {
    const Vec3 ff = grain_fluid_force(uint32_t(s), v, fg, fp, f, grav);
    fx[s] = ff.x, fy[s] = ff.y, fz[s] = ff.z;
    v.fx[s] += ff.x;
    v.fy[s] += ff.y;
    v.fz[s] += ff.z;
  }
}

void CpuBackend::download(State& s) {
  const OmpThreadScope scope(threads_);
  store_history();
  g_.store(s);
  s.params.top = params_.top;
  s.time.t = t_;
  s.time.step = step_;
  if (fluid_on_) {
    FluidState& f = s.fluid;
    f.p = cells_.p, f.phi = cells_.phi, f.dphi_dt = cells_.dphi_dt, f.k = cells_.k;
    f.vx = cells_.vx, f.vy = cells_.vy, f.vz = cells_.vz;
    f.unconverged = fluid_log_.unconverged_run;
    const GrainView v = g_.view();
    f.grain_fx.assign(v.n, 0), f.grain_fy.assign(v.n, 0), f.grain_fz.assign(v.n, 0);
    for (uint32_t sl = 0; sl < v.n; ++sl) {
      const uint32_t i = v.id[sl];
      f.grain_fx[i] = ffx_[sl], f.grain_fy[i] = ffy_[sl], f.grain_fz[i] = ffz_[sl];
    }
  }
}

void CpuBackend::set_params(const SimParams& p) {
  check_params_change(params_, p);
  params_ = p;
}

BackendStatus CpuBackend::status() {
  BackendStatus st;
  st.top = params_.top;
  st.t = t_;
  st.step = step_;
  st.max_contacts_seen = max_seen_;
  fluid_log_.fill(st);
  return st;
}

void CpuBackend::top_wall_first_half() {
  const Real area = params_.domain.length.x * params_.domain.length.y;
  top_wall_half_kick(params_.top, t_, area, Real(0.5) * params_.dt);
  top_wall_drift(params_.top, params_.dt);
}

void CpuBackend::integrate_first_half() {
  top_wall_first_half();
  kick_drift_grains(g_.view(), params_, SlotMask{});
}

// Slots ordered by (cell, id), a function of the state alone, so a restarted run sorts exactly as
// the uninterrupted one.
void CpuBackend::sort_and_bin() {
  tillsim::sort_and_bin(g_, grid_, true, sort_);
  if (++since_compact_ >= kHistoryCompactSteps) {  // the history columns back in slot order
    g_.compact_history();
    since_compact_ = 0;
  }
}

void CpuBackend::prepare_contacts(bool force) {
  if (!verlet_) {
    sort_and_bin();
    return;
  }
  if (!force && list_valid_ && !verlet_list_too_old(g_.view(), list_, grid_, half_skin_, SlotMask{})) return;
  rebuild_list();
}

void CpuBackend::rebuild_list() {
  store_history();  // the sort moves the columns; the build reads them
  pairs_.history_in_list = false;
  sort_and_bin();
  build_verlet_list(g_.view(), grid_, half_skin_, list_, SlotMask{});
  // The pairs' entries take the history from the columns; the per-grain reference keeps it there.
  if (!per_grain_reference_) build_verlet_pairs(g_.view(), list_, pairs_, params_.max_contacts);
  list_valid_ = true;
  ++list_builds_;
}

void CpuBackend::store_history() { store_verlet_pair_history(g_.view(), list_, pairs_, params_.max_contacts); }

void CpuBackend::compute_contacts(Real dt, bool then_kick) {
  const SimParams step_params = params_;  // finish_kick's (the step's dt)
  SimParams p = params_;
  p.dt = dt;
  const GrainView v = g_.view();
  const WallSet walls = make_walls(p);
  if (verlet_ && !per_grain_reference_)
    max_seen_ = gather_pair_contacts(v, list_, pairs_, grid_, p, walls, then_kick ? &step_params : nullptr);
  else
    max_seen_ = gather_grain_contacts(v, verlet_ ? &list_ : nullptr, grid_, p, walls, SlotMask{});
  uint32_t id = 0, count = 0;
  if (max_seen_ > uint32_t(p.max_contacts) && first_contact_overflow(v, p.max_contacts, SlotMask{}, &id, &count))
    throw RunError(contact_overflow_message(id, count, p.max_contacts, step_));
  // Sum in slot order: deterministic. With the Verlet list the slots are those of the last build,
  // so the sum runs in id order instead, in the chunked shape both backends run
  // (verlet_chunk_sum): a function of the state, as the list's force sums are.
  Real f = 0;
  if (verlet_) {
    wall_fz_by_id_.resize(v.n);
    for (uint32_t s = 0; s < v.n; ++s) wall_fz_by_id_[v.id[s]] = v.wall_fz[s];
    const uint32_t chunks = verlet_sum_chunks(v.n);
    wall_partial_.resize(chunks);
    for (uint32_t b = 0; b < chunks; ++b) wall_partial_[b] = verlet_chunk_sum(wall_fz_by_id_.data(), v.n, b);
    f = verlet_sum_of_chunks(wall_partial_.data(), chunks);
  } else {
    for (uint32_t s = 0; s < v.n; ++s) f += v.wall_fz[s];
  }
  params_.top.force = f;
}

void CpuBackend::integrate_second_half() {
  const Real area = params_.domain.length.x * params_.domain.length.y;
  top_wall_half_kick(params_.top, t_, area, Real(0.5) * params_.dt);
  finish_kick_grains(g_.view(), params_, SlotMask{});
}

void CpuBackend::advance(int64_t steps) {
  const OmpThreadScope scope(threads_);
  // With the Verlet list and no fluid forces to add, each grain's second half kick follows its
  // force sum in the gather's loop (it needs nothing else); the top wall's follows the wall force.
  const bool kick_in_gather = verlet_ && !fluid_on_ && !per_grain_reference_;
  for (int64_t k = 0; k < steps; ++k) {
    // The fluid's grain -> grid step after this step's contacts reads the cell bins: fresh ones.
    const bool porosity_step = fluid_on_ && !params_.fluid.fixed_porosity && (step_ + 1) % params_.fluid.n_dem == 0;
    if (verlet_ && list_valid_) {
      // The first half and the rebuild test in one loop (the same operations).
      top_wall_first_half();
      const bool too_far = kick_drift_and_test(g_.view(), params_, list_, grid_, half_skin_, SlotMask{});
      if (porosity_step || too_far) rebuild_list();
    } else {
      integrate_first_half();
      prepare_contacts(porosity_step);
    }
    compute_contacts(params_.dt, kick_in_gather);
    ++step_;
    t_ = clock_step(t_, params_.dt);
    if (fluid_on_) {
      if (step_ % params_.fluid.n_dem == 0) {
        if (!params_.fluid.fixed_porosity) fluid_grain_to_grid(false);
        fluid_solve();
      }
      fluid_forces();
    }
    if (kick_in_gather)
      top_wall_half_kick(params_.top, t_, params_.domain.length.x * params_.domain.length.y, Real(0.5) * params_.dt);
    else
      integrate_second_half();
  }
}

}  // namespace tillsim
