// The run watchdog: the CPU backend's scan, the host reference scan and the messages.
#include "tillsim/watchdog.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <sstream>

#include "cpu_backend.h"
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

WatchdogReport CpuBackend::check(const SimParams& /*p*/, const WatchdogLimits& lim) {
  const OmpThreadScope scope(threads_);
  const GrainView v = g_.view();
  const SimParams p = params_;
  WatchdogReport r;
  r.step = step_;
  r.t = t_;
  // Grain problems: the lowest code, then the lowest id (deterministic whatever the threads).
  uint64_t best = UINT64_MAX;
#pragma omp parallel for schedule(static) reduction(min : best)
  for (int64_t s = 0; s < int64_t(v.n); ++s) {
    const uint32_t code = watchdog_grain(uint32_t(s), v, p, lim);
    if (code != kWatchOk) best = std::min(best, (uint64_t(code) << 32) | v.id[s]);
  }
  if (best != UINT64_MAX) {
    r.code = uint32_t(best >> 32);
    const uint32_t id = uint32_t(best & 0xFFFFFFFFu);
    for (uint32_t s = 0; s < v.n; ++s)
      if (v.id[s] == id) {
        fill_grain(r, v, s);
        if (r.code == kWatchTooFast) {
          r.value = norm(r.v) * p.dt / r.radius;
          r.limit = lim.step_fraction;
        }
        if (r.code == kWatchSpin) {  // rad per step
          r.value = norm(Vec3{v.wx[s], v.wy[s], v.wz[s]}) * p.dt;
          r.limit = lim.step_fraction;
        }
        break;
      }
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
  const CellGrid grid = grid_;
  Real worst = 0;
#pragma omp parallel for schedule(static) reduction(max : worst)
  for (int64_t s = 0; s < int64_t(v.n); ++s) {
    uint32_t q;
    worst = std::max(worst, watchdog_overlap(uint32_t(s), v, grid, walls, &q));
  }
  if (worst > lim.overlap_fraction) {
    for (uint32_t s = 0; s < v.n; ++s) {
      uint32_t q;
      if (watchdog_overlap(s, v, grid, walls, &q) == worst) {
        r.code = kWatchOverlap;
        fill_grain(r, v, s);
        r.partner = q;
        r.value = worst;
        r.limit = lim.overlap_fraction;
        break;
      }
    }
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
