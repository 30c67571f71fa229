#include "cpu_backend.h"

#include <algorithm>
#include <sstream>

#include "tillsim/error.h"
#include "tillsim/physics/contact_gather.h"
#include "tillsim/physics/integrator.h"
#include "tillsim/physics/walls.h"

#if defined(_OPENMP)
#include <omp.h>
#endif

namespace tillsim {

std::string CpuBackend::description() const {
  std::ostringstream m;
  int threads = 1;
#if defined(_OPENMP)
  threads = omp_get_max_threads();
#endif
  m << "CPU backend, " << threads << " OpenMP thread" << (threads == 1 ? "" : "s");
  return m.str();
}

void CpuBackend::upload(const State& s) {
  params_ = s.params;
  t_ = s.time.t;
  step_ = s.time.step;
  g_.load(s);
  Real r_max = 0;
  for (Real r : s.grains.radius) r_max = std::max(r_max, r);
  grid_ = make_cell_grid(params_, r_max);
  g_.cell_start.assign(grid_.n_cells(), 0);
  g_.cell_end.assign(grid_.n_cells(), 0);
  if (step_ == 0) {
    // A fresh input has no forces yet: evaluate them at t = 0 with no tangential increment, so
    // the first half kick uses F(0) (velocity Verlet) and new contacts start with zero history.
    sort_and_bin();
    compute_contacts(Real(0));
  }
  // Otherwise forces, torques, wall force and history come from the file (exact restart); the
  // first step sorts the grains.
}

void CpuBackend::download(State& s) {
  g_.store(s);
  s.params.top = params_.top;
  s.time.t = t_;
  s.time.step = step_;
}

void CpuBackend::set_params(const SimParams& p) {
  params_ = p;
}

BackendStatus CpuBackend::status() {
  BackendStatus st;
  st.top = params_.top;
  st.t = t_;
  st.step = step_;
  st.max_contacts_seen = max_seen_;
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
  if (identity)
    g_.keep_order();
  else
    g_.reorder(order_);
}

void CpuBackend::compute_contacts(Real dt) {
  SimParams p = params_;
  p.dt = dt;
  const WallSet walls = make_walls(p);
  const GrainView v = g_.view();
  const HistoryView prev = g_.previous_history();
  const CellGrid grid = grid_;
  uint32_t max_seen = 0;
#pragma omp parallel for schedule(static) reduction(max : max_seen)
  for (int64_t s = 0; s < int64_t(v.n); ++s) {
    gather_contacts(uint32_t(s), v, prev, grid, p, walls);
    max_seen = std::max(max_seen, v.n_contacts[s]);
  }
  max_seen_ = max_seen;
  if (max_seen > uint32_t(p.max_contacts)) {
    for (uint32_t s = 0; s < v.n; ++s)
      if (v.n_contacts[s] > uint32_t(p.max_contacts))
        throw RunError(contact_overflow_message(v.id[s], v.n_contacts[s], p.max_contacts, step_));
  }
  // Sum in slot order: deterministic.
  Real f = 0;
  for (uint32_t s = 0; s < v.n; ++s) f += v.wall_fz[s];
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

void CpuBackend::advance(int64_t steps) {
  for (int64_t k = 0; k < steps; ++k) {
    integrate_first_half();
    sort_and_bin();
    compute_contacts(params_.dt);
    ++step_;
    t_ += params_.dt;
    integrate_second_half();
  }
}

}  // namespace tillsim
