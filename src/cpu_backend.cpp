#include "cpu_backend.h"

#include "cpu_pair_batch.h"

#include <algorithm>
#include <cstdint>
#include <sstream>
#include <utility>

#include "tillsim/error.h"
#include "tillsim/fluid.h"
#include "tillsim/limits.h"
#include "tillsim/physics/contact_gather.h"
#include "tillsim/physics/integrator.h"
#include "tillsim/physics/verlet_pairs.h"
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
  check_cpu_memory(
      s, available_host_memory(memory_limit_bytes_));  // before allocating (RunError with the grains that fit)
  params_ = s.params;
  t_ = s.time.t;
  step_ = s.time.step;
  g_.load(s);
  since_compact_ = 0;
  Real r_max = 0;
  for (Real r : s.grains.radius) r_max = std::max(r_max, r);
  list_valid_ = false;
  history_in_list_ = false;
  list_builds_ = 0;
  if (verlet_) {
    // The skin is skin_ x 2 r_max; cells of 2 r_max + skin hold every candidate in the 27 cells.
    half_skin_ = Real(skin_) * r_max;
    try {
      grid_ = make_cell_grid(params_, r_max + half_skin_);
    } catch (const InputError& e) {
      throw InputError(std::string(e.what()) + " (the Verlet list's cells are 2 r_max (1 + skin) wide: a smaller " +
                       "--skin, or --neighbour-list cells)");
    }
  } else {
    grid_ = make_cell_grid(params_, r_max);
  }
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
  fluid_log_.reset(s.fluid.unconverged);
  if (!fluid_on_) return;
  const FluidParams& fp = params_.fluid;
  fgrid_ = make_fluid_grid(params_);
  const size_t nc = fgrid_.n_cells();
  FluidArrays staged = stage_fluid_arrays(s, fgrid_);
  cell_p_ = std::move(staged.p), cell_phi_ = std::move(staged.phi), cell_dphi_ = std::move(staged.dphi_dt);
  cell_k_ = std::move(staged.k), cell_vx_ = std::move(staged.vx), cell_vy_ = std::move(staged.vy),
  cell_vz_ = std::move(staged.vz);
  for (auto* a : {&cell_p_next_, &cell_p_old_, &cell_src_, &cell_gx_, &cell_gy_, &cell_gz_, &cell_face_x_,
                  &cell_face_y_, &cell_face_z_, &cell_b_, &cell_inv_diag_})
    a->assign(nc, 0);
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
    for (size_t c = size_t(k_top) * size_t(fgrid_.nx) * size_t(fgrid_.ny); c < nc; ++c) cell_p_[c] = pt;
    if (!fp.fixed_porosity) fluid_grain_to_grid(true);
    fluid_gradients();
    fluid_forces();
  } else {
    fluid_gradients();  // a function of p alone: the same bits as after the solve that wrote p
  }
}

// Fluid loops over few cells are cheaper on one thread than a parallel region (the Jacobi loop
// opens one per sweep).
// The residual's max-reduction keeps NaNs (jacobi_residual_combine), as the CUDA one does.
#pragma omp declare reduction(jmax:JacobiResidual                                   \
                              : omp_out = jacobi_residual_combine(omp_out, omp_in)) \
    initializer(omp_priv = JacobiResidual{})
constexpr uint32_t kFluidParallelCells = 4096;

FluidView CpuBackend::fluid_view() {
  FluidView f;
  f.n_cells = fgrid_.n_cells();
  f.p = cell_p_.data(), f.p_next = cell_p_next_.data(), f.p_old = cell_p_old_.data();
  f.phi = cell_phi_.data(), f.dphi_dt = cell_dphi_.data(), f.k = cell_k_.data();
  f.vx = cell_vx_.data(), f.vy = cell_vy_.data(), f.vz = cell_vz_.data();
  f.src = cell_src_.data();
  f.gx = cell_gx_.data(), f.gy = cell_gy_.data(), f.gz = cell_gz_.data();
  f.face_x = cell_face_x_.data(), f.face_y = cell_face_y_.data(), f.face_z = cell_face_z_.data(), f.b = cell_b_.data(),
  f.inv_diag = cell_inv_diag_.data();
  return f;
}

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
#pragma omp parallel for schedule(static) if (f.n_cells >= kFluidParallelCells)
  for (int64_t c = 0; c < int64_t(f.n_cells); ++c) fluid_cell_gradient(uint32_t(c), fg, f);
}

void CpuBackend::fluid_solve() {
  const FluidParams fp = params_.fluid;
  const FluidGrid fg = fgrid_;
  const Real dt_f = Real(fp.n_dem) * params_.dt;
  const int32_t k_top = fluid_top_layer(fg, params_.top);
  const Real pt = fluid_p_top(fp, t_);
  const JacobiSchedule sched = JacobiSchedule::of(fp);
  // Chebyshev: rho^2 of the bound of J's spectrum, omega of the next sweep.
  Real rho2 = 0, omega = JacobiSchedule::first_omega();
  {
    // Source, p_old, the rows of this step and the Dirichlet layers (darcy_prepare_cell); the max
    // of the rows' Jacobi ratios bounds J's spectrum (the device reduces it the same way).
    const FluidView f = fluid_view();
    JacobiResidual rho{};  // max_dp holds the bound
#pragma omp parallel for schedule(static) reduction(jmax : rho) if (f.n_cells >= kFluidParallelCells)
    for (int64_t c = 0; c < int64_t(f.n_cells); ++c)
      rho =
          jacobi_residual_combine(rho, JacobiResidual{darcy_prepare_cell(uint32_t(c), fg, fp, f, dt_f, k_top, pt), 0});
    rho2 = JacobiSchedule::chebyshev_rho2(rho);
  }
  bool converged = false;
  Real residual = 0;
  int32_t it = 0;
  while (it < sched.max_iter) {
    ++it;
    const bool check = sched.is_check(it);
    const FluidView f = fluid_view();
    JacobiResidual res{};
    // p_next holds the iterate before last (Chebyshev reads it at its own cell only).
    auto update = [&](int64_t c) {
      return sched.update(darcy_jacobi_update(uint32_t(c), fg, f, k_top, pt), f.p_next[c], omega, it);
    };
    if (check) {
#pragma omp parallel for schedule(static) reduction(jmax : res) if (f.n_cells >= kFluidParallelCells)
      for (int64_t c = 0; c < int64_t(f.n_cells); ++c) {
        const Real pn = update(c);
        f.p_next[c] = pn;
        res = jacobi_residual_combine(res, jacobi_cell_residual(pn, f.p[c]));
      }
    } else {
#pragma omp parallel for schedule(static) if (f.n_cells >= kFluidParallelCells)
      for (int64_t c = 0; c < int64_t(f.n_cells); ++c) f.p_next[c] = update(c);
    }
    omega = sched.next_omega(it, rho2, omega);
    cell_p_.swap(cell_p_next_);  // (the buffers alternate as JacobiSchedule::read_buffer)
    if (check) {
      residual = jacobi_scaled_residual(res);
      if (sched.converged(residual)) {
        converged = true;
        break;
      }
    }
  }
  fluid_log_.record(converged, it, residual, step_, fp);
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
    f.p = cell_p_, f.phi = cell_phi_, f.dphi_dt = cell_dphi_, f.k = cell_k_;
    f.vx = cell_vx_, f.vy = cell_vy_, f.vz = cell_vz_;
    f.unconverged = fluid_log_.unconverged_run;
    const GrainView v = g_.view();
    f.grain_fx.assign(v.n, 0), f.grain_fy.assign(v.n, 0), f.grain_fz.assign(v.n, 0);
    for (uint32_t sl = 0; sl < v.n; ++sl) {
      const uint32_t i = v.id[sl];
      f.grain_fx[i] = ffx_[sl], f.grain_fy[i] = ffy_[sl], f.grain_fz[i] = ffz_[sl];
    }
  }
}

// Parameters that size or shape the uploaded storage (history slots, cell grid, fluid grid) cannot
// change here: that needs a new upload().
void CpuBackend::set_params(const SimParams& p) {
  const Domain& a = params_.domain;
  const Domain& b = p.domain;
  const bool same_domain = a.origin.x == b.origin.x && a.origin.y == b.origin.y && a.origin.z == b.origin.z &&
                           a.length.x == b.length.x && a.length.y == b.length.y && a.length.z == b.length.z &&
                           a.periodic_x == b.periodic_x && a.periodic_y == b.periodic_y;
  const FluidParams& fa = params_.fluid;
  const FluidParams& fb = p.fluid;
  const bool same_fluid_grid = fa.enabled == fb.enabled && fa.nx == fb.nx && fa.ny == fb.ny && fa.nz == fb.nz;
  if (p.max_contacts != params_.max_contacts || !same_domain || !same_fluid_grid)
    throw RunError(
        "set_params cannot change max_contacts, the domain or the fluid grid of an uploaded state: upload "
        "the state again");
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

void CpuBackend::integrate_first_half() {
  const Real area = params_.domain.length.x * params_.domain.length.y;
  top_wall_half_kick(params_.top, t_, area, Real(0.5) * params_.dt);
  top_wall_drift(params_.top, params_.dt);
  const GrainView v = g_.view();
  const SimParams p = params_;
#pragma omp parallel for schedule(static)
  for (int64_t s = 0; s < int64_t(v.n); ++s) kick_drift(uint32_t(s), v, p);
}

// Counting sort by cell, visiting grains in id order: slots are ordered by (cell, id), a function
// of the state alone, so a restarted run sorts exactly as the uninterrupted one.
void CpuBackend::sort_and_bin() {
  const uint32_t n = g_.size();
  const uint32_t nc = grid_.n_cells();
  GrainView v = g_.view();
  cell_of_.resize(n);
  std::vector<uint32_t> slot_of_id(n);
  for (uint32_t s = 0; s < n; ++s) {
    cell_of_[s] = cell_of(Vec3{v.x[s], v.y[s], v.z[s]}, grid_);
    slot_of_id[v.id[s]] = s;
  }
  cursor_.assign(nc + 1, 0);
  for (uint32_t s = 0; s < n; ++s) ++cursor_[cell_of_[s] + 1];
  for (uint32_t c = 0; c < nc; ++c) cursor_[c + 1] += cursor_[c];
  for (uint32_t c = 0; c < nc; ++c) {
    g_.cell_start[c] = cursor_[c];
    g_.cell_end[c] = cursor_[c + 1];
  }
  order_.resize(n);
  for (uint32_t i = 0; i < n; ++i) {
    const uint32_t s = slot_of_id[i];
    order_[cursor_[cell_of_[s]]++] = s;
  }
  // Grains rarely change cell between steps: skip the gather when the order is unchanged.
  bool identity = true;
  for (uint32_t k = 0; k < n && identity; ++k) identity = order_[k] == k;
  if (!identity) g_.reorder(order_);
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
  if (!force && list_valid_ && !list_too_old()) return;
  rebuild_list();
}

void CpuBackend::rebuild_list() {
  store_history();  // the sort moves the columns; the build reads them
  history_in_list_ = false;
  sort_and_bin();
  build_list();
}

VerletListView CpuBackend::list_view() {
  return {list_start_.data(), list_partner_.data(), list_x0_.data(), list_y0_.data(), list_z0_.data()};
}

// Whether any grain has moved more than half the skin since the build (an OR: exact, any order).
bool CpuBackend::list_too_old() {
  const GrainView v = g_.view();
  const VerletListView l = list_view();
  const CellGrid grid = grid_;
  const Real h2 = half_skin_ * half_skin_;
  int too_far = 0;
#pragma omp parallel for schedule(static) reduction(|| : too_far)
  for (int64_t s = 0; s < int64_t(v.n); ++s) too_far = too_far || verlet_moved_too_far(uint32_t(s), v, l, grid, h2);
  return too_far != 0;
}

// The candidates of every slot after a fresh bin: count, offsets (prefix sum in slot order), fill.
void CpuBackend::build_list() {
  const GrainView v = g_.view();
  const CellGrid grid = grid_;
  const Real h = half_skin_;
  const uint32_t n = v.n;
  list_start_.assign(size_t(n) + 1, 0);
  uint32_t* start = list_start_.data();
#pragma omp parallel for schedule(static)
  for (int64_t s = 0; s < int64_t(n); ++s) start[s + 1] = verlet_count_candidates(uint32_t(s), v, grid, h);
  uint64_t total = 0;
  for (uint32_t s = 0; s < n; ++s) {
    total += start[s + 1];
    if (total > UINT32_MAX)
      throw RunError("the Verlet list has more than 2^32 candidates: use a smaller --skin or --neighbour-list cells");
    start[s + 1] = uint32_t(total);
  }
  list_partner_.resize(total);
  uint32_t* partner = list_partner_.data();
#pragma omp parallel for schedule(static)
  for (int64_t s = 0; s < int64_t(n); ++s) verlet_fill_candidates(uint32_t(s), v, grid, h, partner + start[s]);
  list_x0_.assign(v.x, v.x + n);
  list_y0_.assign(v.y, v.y + n);
  list_z0_.assign(v.z, v.z + n);
  build_pairs();
  list_valid_ = true;
  ++list_builds_;
}

// The pairs of the list (verlet_pairs.h): slot s owns its candidates of higher id, a suffix of its
// list (ascending id); each entry's mirror is the same pair's entry in the partner's list. Then the
// entries' history rows from the columns (the list holds them until the next build).
void CpuBackend::build_pairs() {
  const GrainView v = g_.view();
  const uint32_t n = v.n;
  const size_t entries = list_partner_.size();
  const uint32_t* start = list_start_.data();
  const uint32_t* partner = list_partner_.data();
  own_begin_.resize(n);
  uint32_t* own = own_begin_.data();
#pragma omp parallel for schedule(static)
  for (int64_t s = 0; s < int64_t(n); ++s) {
    uint32_t k = start[s];
    while (k < start[s + 1] && v.id[partner[k]] < v.id[s]) ++k;
    own[s] = k;
  }
  mirror_.resize(entries);
  uint32_t* mirror = mirror_.data();
  int missing = 0;
#pragma omp parallel for schedule(static) reduction(|| : missing)
  for (int64_t s = 0; s < int64_t(n); ++s) {
    for (uint32_t k = start[s]; k < start[s + 1]; ++k) {
      const uint32_t t = partner[k];
      uint32_t q = start[t];
      while (q < start[t + 1] && partner[q] != uint32_t(s)) ++q;
      missing = missing || q == start[t + 1];
      mirror[k] = q;
    }
  }
  if (missing)  // verlet_candidate is symmetric: a one-sided candidate is a bug, not bad input
    throw RunError("the Verlet list holds a pair on one side only: use --neighbour-list cells");
  entry_state_.assign(entries, 0);
  entry_d_.resize(entries), entry_f_.resize(entries), entry_tq_.resize(entries);
  wall_state_.assign(size_t(kMaxWalls) * n, 0);
  wall_d_.resize(size_t(kMaxWalls) * n);
  if (per_grain_reference_) return;  // the columns stay the history
  const VerletListView l = list_view();
  const VerletPairsView pv = pairs_view();
  const uint32_t maxc = uint32_t(params_.max_contacts);
#pragma omp parallel for schedule(static)
  for (int64_t s = 0; s < int64_t(n); ++s) verlet_load_history(uint32_t(s), v, l, pv, maxc);
  history_in_list_ = true;
}

VerletPairsView CpuBackend::pairs_view() {
  return {own_begin_.data(), mirror_.data(),  entry_state_.data(), entry_d_.data(),
          entry_f_.data(),   entry_tq_.data(), wall_state_.data(),  wall_d_.data()};
}

// The history columns from the list's entries (before a sort moves them, and for a download).
void CpuBackend::store_history() {
  if (!history_in_list_) return;
  const GrainView v = g_.view();
  const VerletListView l = list_view();
  const VerletPairsView pv = pairs_view();
  const uint32_t maxc = uint32_t(params_.max_contacts);
#pragma omp parallel for schedule(static)
  for (int64_t s = 0; s < int64_t(v.n); ++s) verlet_store_history(uint32_t(s), v, l, pv, maxc);
}

// Pass 1 of the pair gather takes slots in chunks, and the pairs of a chunk in batches of lanes
// whose roots and quotients the CPU overlaps (any sizes give the same bits).
constexpr int64_t kPairChunk = 64;
constexpr int kPairLanes = 8;

void CpuBackend::compute_contacts(Real dt, bool then_kick) {
  const SimParams step_params = params_;  // finish_kick's (the step's dt)
  SimParams p = params_;
  p.dt = dt;
  const WallSet walls = make_walls(p);
  const GrainView v = g_.view();
  const CellGrid grid = grid_;
  uint32_t max_seen = 0;
  if (verlet_ && per_grain_reference_) {
    const VerletListView l = list_view();
#pragma omp parallel for schedule(static) reduction(max : max_seen)
    for (int64_t s = 0; s < int64_t(v.n); ++s) {
      gather_contacts_listed(uint32_t(s), v, l, grid, p, walls);
      max_seen = std::max(max_seen, v.n_contacts[s]);
    }
  } else if (verlet_) {
    const VerletListView l = list_view();
    const VerletPairsView pv = pairs_view();
#pragma omp parallel
    {
#pragma omp for schedule(static)
      for (int64_t c = 0; c < int64_t(v.n); c += kPairChunk)
        verlet_pair_pass<kPairLanes>(uint32_t(c), uint32_t(std::min<int64_t>(c + kPairChunk, v.n)), v, l, pv, grid, p,
                                      CpuPairBatch{});
      // (the implied barrier: every record is written before any grain reads one)
#pragma omp for schedule(static) reduction(max : max_seen)
      for (int64_t s = 0; s < int64_t(v.n); ++s) {
        verlet_gather_pass(uint32_t(s), v, l, pv, p, walls);
        max_seen = std::max(max_seen, v.n_contacts[s]);
        if (then_kick) finish_kick(uint32_t(s), v, step_params);
      }
    }
  } else {
#pragma omp parallel for schedule(static) reduction(max : max_seen)
    for (int64_t s = 0; s < int64_t(v.n); ++s) {
      gather_contacts(uint32_t(s), v, grid, p, walls);
      max_seen = std::max(max_seen, v.n_contacts[s]);
    }
  }
  max_seen_ = max_seen;
  if (max_seen > uint32_t(p.max_contacts)) {
    for (uint32_t s = 0; s < v.n; ++s)
      if (v.n_contacts[s] > uint32_t(p.max_contacts))
        throw RunError(contact_overflow_message(v.id[s], v.n_contacts[s], p.max_contacts, step_));
  }
  // Sum in slot order: deterministic. With the Verlet list the slots are those of the last build,
  // so the sum runs in id order instead: a function of the state, as the list's force sums are.
  Real f = 0;
  if (verlet_) {
    wall_fz_by_id_.resize(v.n);
    for (uint32_t s = 0; s < v.n; ++s) wall_fz_by_id_[v.id[s]] = v.wall_fz[s];
    for (uint32_t i = 0; i < v.n; ++i) f += wall_fz_by_id_[i];
  } else {
    for (uint32_t s = 0; s < v.n; ++s) f += v.wall_fz[s];
  }
  params_.top.force = f;
}

void CpuBackend::integrate_second_half() {
  const Real area = params_.domain.length.x * params_.domain.length.y;
  top_wall_half_kick(params_.top, t_, area, Real(0.5) * params_.dt);
  const GrainView v = g_.view();
  const SimParams p = params_;
#pragma omp parallel for schedule(static)
  for (int64_t s = 0; s < int64_t(v.n); ++s) finish_kick(uint32_t(s), v, p);
}

// The Verlet list's first half: kick and drift of every grain and, in the same loop, whether it has
// moved more than half the skin (one parallel region instead of two; the same operations).
bool CpuBackend::integrate_first_half_and_test() {
  const Real area = params_.domain.length.x * params_.domain.length.y;
  top_wall_half_kick(params_.top, t_, area, Real(0.5) * params_.dt);
  top_wall_drift(params_.top, params_.dt);
  const GrainView v = g_.view();
  const SimParams p = params_;
  const VerletListView l = list_view();
  const CellGrid grid = grid_;
  const Real h2 = half_skin_ * half_skin_;
  int too_far = 0;
#pragma omp parallel for schedule(static) reduction(|| : too_far)
  for (int64_t s = 0; s < int64_t(v.n); ++s) {
    kick_drift(uint32_t(s), v, p);
    too_far = too_far || verlet_moved_too_far(uint32_t(s), v, l, grid, h2);
  }
  return too_far != 0;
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
      const bool too_far = integrate_first_half_and_test();
      if (porosity_step || too_far) rebuild_list();
    } else {
      integrate_first_half();
      prepare_contacts(porosity_step);
    }
    compute_contacts(params_.dt, kick_in_gather);
    ++step_;
    t_ += params_.dt;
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
