// SlabEngine's reductions: the sums over the grains and the watchdog scan, each rank over the
// grains it owns (its ghosts are other ranks' grains), combined over the ranks (rank_reductions).
#include "cpu_backend.h"
#include "mpi/comm.h"
#include "mpi/rank_reductions.h"
#include "mpi/slab_engine.h"
#include "tillsim/physics/history_column.h"
#include "watchdog_scan.h"

namespace tillsim {

GrainSums SlabEngine::grain_sums() {
  GrainSums mine;
  mpi::collectively(comm_, [&] {
    const GrainView v = g_.view();
    for (uint32_t s = 0; s < v.n; ++s) {
      if (!owned_[s]) continue;
      GrainMotion m;
      m.r = v.r[s], m.z = v.z[s];
      m.vx = v.vx[s], m.vy = v.vy[s], m.vz = v.vz[s];
      m.wx = v.wx[s], m.wy = v.wy[s], m.wz = v.wz[s];
      m.flags = v.flags[s];
      const TableColumnRows rows(v, v.h_col[s]);  // the rows up to the first empty one, as a download stores
      for (int32_t k = 0; k < params_.max_contacts; ++k) {
        const uint32_t q = rows.partner_at(uint32_t(k));
        if (q == kNoPartner) break;
        if (!is_wall_partner(q)) ++m.contacts;
      }
      mine.add_grain(m, params_.material.rho_s);
    }
  });
  return mpi::sum_over_ranks(comm_, mine);
}

WatchdogReport SlabEngine::check(const WatchdogLimits& limits) {
  WatchdogLimits lim = limits;
  mpi::broadcast(comm_, lim);
  const OmpThreadScope scope(options_.threads);
  const GrainView v = g_.view();
  WatchdogReport r;
  r.step = step_;
  r.t = t_;
  // The grains' problems: the lowest (code, id) of all ranks, reported by the rank that owns it.
  const uint64_t key = mpi::min_of(comm_, watchdog_first_grain_problem(v, params_, lim, mask()));
  if (key != kNoWatchKey) {
    const uint32_t s = slot_of_id(v, uint32_t(key), mask());
    if (s < v.n) watchdog_grain_report(r, key, v, s, params_, lim);
    return mpi::report_of_the_rank_that_has_it(comm_, r, s < v.n);
  }
  if (watchdog_top_wall(params_.top, params_.domain) != kWatchOk) {  // (the same wall on every rank)
    r.code = kWatchWall;
    r.value = params_.top.z;
    return r;
  }
  // Overlaps, from the bins of the last build, whose cells hold every partner within the
  // contact range (owned or ghost), as one rank's: none before the first step or build.
  if (step_ == 0 || !list_valid_) return r;
  const WallSet walls = make_walls(params_);
  const Real worst = mpi::max_over_ranks(comm_, watchdog_worst_overlap(v, grid_, walls, mask()));
  if (!(worst > lim.overlap_fraction)) return r;
  // The first grain with that overlap in one rank's slot order, (cell, id), and its report.
  const uint64_t first = mpi::min_of(comm_, watchdog_first_overlap(v, grid_, walls, mask(), worst));
  const uint32_t s = slot_of_id(v, uint32_t(first), mask());
  if (s < v.n) watchdog_overlap_report(r, v, s, grid_, walls, worst, lim);
  return mpi::report_of_the_rank_that_has_it(comm_, r, s < v.n);
}

}  // namespace tillsim
