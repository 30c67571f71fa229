// The run watchdog: the CPU backend's scan, the host reference scan and the messages.
#include "tillsim/watchdog.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <sstream>

#include "cpu_backend.h"
#include "watchdog_scan.h"
#include "tillsim/backend.h"

namespace tillsim {

namespace {

void fill_grain(WatchdogReport& r, const GrainView& v, uint32_t s) {
  r.grain = v.id[s];
  r.x = {v.x[s], v.y[s], v.z[s]};
  r.v = {v.vx[s], v.vy[s], v.vz[s]};
  r.radius = v.r[s];
}

}  // namespace

uint64_t watchdog_first_grain_problem(const GrainView& v, const SimParams& p, const WatchdogLimits& lim, SlotMask m) {
  // The lowest code, then the lowest id: deterministic whatever the threads or the split.
  uint64_t best = kNoWatchKey;
#pragma omp parallel for schedule(static) reduction(min : best)
  for (int64_t s = 0; s < int64_t(v.n); ++s) {
    if (!m.has(uint32_t(s))) continue;
    const uint32_t code = watchdog_grain(uint32_t(s), v, p, lim);
    if (code != kWatchOk) best = std::min(best, (uint64_t(code) << 32) | v.id[s]);
  }
  return best;
}

void watchdog_grain_report(WatchdogReport& r, uint64_t key, const GrainView& v, uint32_t s, const SimParams& p,
                           const WatchdogLimits& lim) {
  r.code = uint32_t(key >> 32);
  fill_grain(r, v, s);
  if (r.code == kWatchTooFast) {
    r.value = norm(r.v) * p.dt / r.radius;
    r.limit = lim.step_fraction;
  }
  if (r.code == kWatchSpin) {  // rad per step
    r.value = norm(Vec3{v.wx[s], v.wy[s], v.wz[s]}) * p.dt;
    r.limit = lim.step_fraction;
  }
}

Real watchdog_worst_overlap(const GrainView& v, const CellGrid& grid, const WallSet& walls, SlotMask m) {
  Real worst = 0;
#pragma omp parallel for schedule(static) reduction(max : worst)
  for (int64_t s = 0; s < int64_t(v.n); ++s) {
    if (!m.has(uint32_t(s))) continue;
    uint32_t q;
    worst = std::max(worst, watchdog_overlap(uint32_t(s), v, grid, walls, &q));
  }
  return worst;
}

uint64_t watchdog_first_overlap(const GrainView& v, const CellGrid& grid, const WallSet& walls, SlotMask m,
                                Real worst) {
  for (uint32_t s = 0; s < v.n; ++s) {  // slots in (cell, id) order: the first is the lowest key
    uint32_t q;
    if (!m.has(s) || watchdog_overlap(s, v, grid, walls, &q) != worst) continue;
    // The cell of slot s: the first whose bin ends after it (the bins are consecutive).
    const uint32_t cell = uint32_t(std::upper_bound(v.cell_end, v.cell_end + grid.n_cells(), s) - v.cell_end);
    return (uint64_t(cell) << 32) | v.id[s];
  }
  return kNoWatchKey;
}

void watchdog_overlap_report(WatchdogReport& r, const GrainView& v, uint32_t s, const CellGrid& grid,
                             const WallSet& walls, Real worst, const WatchdogLimits& lim) {
  uint32_t q;
  watchdog_overlap(s, v, grid, walls, &q);
  r.code = kWatchOverlap;
  fill_grain(r, v, s);
  r.partner = q;
  r.value = worst;
  r.limit = lim.overlap_fraction;
}

uint32_t slot_of_id(const GrainView& v, uint32_t id, SlotMask m) {
  for (uint32_t s = 0; s < v.n; ++s)
    if (m.has(s) && v.id[s] == id) return s;
  return v.n;
}

WatchdogReport CpuBackend::check(const SimParams& /*p*/, const WatchdogLimits& lim) {
  const OmpThreadScope scope(threads_);
  const GrainView v = g_.view();
  const SimParams p = params_;
  WatchdogReport r;
  r.step = step_;
  r.t = t_;
  const uint64_t key = watchdog_first_grain_problem(v, p, lim, SlotMask{});
  if (key != kNoWatchKey) {
    watchdog_grain_report(r, key, v, slot_of_id(v, uint32_t(key), SlotMask{}), p, lim);
    return r;
  }
  if (watchdog_top_wall(p.top, p.domain) != kWatchOk) {
    r.code = kWatchWall;
    r.value = p.top.z;
    return r;
  }
  // Overlaps: needs the cell bounds of the current positions, which the last bin left (the
  // second half kick moves no grain). Before the first step of a restart there are none.
  if (step_ == 0 || g_.cell_start.size() != grid_.n_cells()) return r;
  const WallSet walls = make_walls(p);
  const Real worst = watchdog_worst_overlap(v, grid_, walls, SlotMask{});
  if (worst > lim.overlap_fraction) {
    const uint64_t first = watchdog_first_overlap(v, grid_, walls, SlotMask{}, worst);
    watchdog_overlap_report(r, v, slot_of_id(v, uint32_t(first), SlotMask{}), grid_, walls, worst, lim);
  }
  return r;
}

WatchdogReport Backend::check(const SimParams& p, const WatchdogLimits& lim) {
  State s;
  s.params = p;
  download(s);
  return watchdog_scan(s, lim);
}

WatchdogReport watchdog_scan(const State& s, const WatchdogLimits& lim) {
  State t = s;
  t.params.fluid.enabled = 0;
  const int64_t step = s.time.step;
  t.time.step = std::max<int64_t>(step, 1);  // upload() then evaluates no forces
  CpuBackend b;
  b.upload(t);
  b.sort_and_bin();
  WatchdogReport r = b.check(t.params, lim);
  r.step = step;
  return r;
}

std::string watchdog_message(const WatchdogReport& r, const SimParams& p) {
  std::ostringstream m;
  m.precision(6);
  const std::string at = " at step " + std::to_string(r.step) + " (t = ";
  auto grain = [&]() {
    std::ostringstream g;
    g.precision(6);
    g << "grain " << r.grain << " (at (" << r.x.x << ", " << r.x.y << ", " << r.x.z << ") m, velocity (" << r.v.x
      << ", " << r.v.y << ", " << r.v.z << ") m/s, radius " << r.radius << " m)";
    return g.str();
  };
  switch (r.code) {
    case kWatchNonFinite:
      m << "watchdog: " << grain() << " has a non-finite position, velocity or force" << at << r.t
        << " s): the run diverged; likely causes: a time step too large for the contact stiffness (dt = " << p.dt
        << " s; use params/dt = 0 for the automatic step), large initial overlaps, or a material stiffness E far "
           "off";
      break;
    case kWatchOutside:
      m << "watchdog: " << grain() << " left the domain" << at << r.t
        << " s): likely causes: a time step too large (dt = " << p.dt
        << " s), large initial overlaps that launched it, or a missing wall; check params/dt and the packing";
      break;
    case kWatchTooFast:
      m << "watchdog: " << grain() << " moves " << r.value << " of its radius per step (limit " << r.limit << ")" << at
        << r.t << " s): the time step is likely too large (dt = " << p.dt
        << " s; use params/dt = 0 for the automatic step), or initial overlaps or a stiff contact launched it";
      break;
    case kWatchSpin:
      m << "watchdog: " << grain() << " turns " << r.value << " rad per step (|w| = " << r.value / p.dt
        << " rad/s; limit " << r.limit << ": its surface would move that fraction of its radius)" << at << r.t
        << " s): likely causes: a damaged or edited grains/angular_velocity, a time step too large (dt = " << p.dt
        << " s; use params/dt = 0 for the automatic step), or a stiff contact that set it spinning";
      break;
    case kWatchOverlap:
      m << "watchdog: " << grain() << " overlaps "
        << (is_wall_partner(r.partner) ? std::string("the ") + wall_name(int32_t(r.partner - kWallPartnerBase))
                                       : "grain " + std::to_string(r.partner))
        << " by " << r.value << " of the smaller radius (limit " << r.limit << ")" << at << r.t
        << " s): likely causes: a material stiffness E too low for the load (E = " << p.material.E
        << " Pa), a time step too large (dt = " << p.dt << " s), or initial overlaps";
      break;
    case kWatchWall:
      m << "watchdog: the top wall is at z = " << r.value << " m, outside the domain (" << p.domain.origin.z << ", "
        << p.domain.origin.z + p.domain.length.z << "] m" << at << r.t
        << " s): likely causes: a wall mass too small or a stress too large for the stiffness, a time step too large "
           "(dt = "
        << p.dt << " s), or a prescribed velocity that drives it out";
      break;
    default:
      m << "watchdog: no problem";
  }
  return m.str();
}

}  // namespace tillsim
