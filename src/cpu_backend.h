// The CPU backend: the reference implementation, OpenMP over grains, same physics functions as CUDA.
#pragma once
#include "cpu_stages.h"
#include "fluid_cells.h"
#include "grain_storage.h"
#include "tillsim/backend.h"
#include "tillsim/backend_options.h"
#include "tillsim/fluid_solve_log.h"
#include "tillsim/physics/fluid.h"
#include "tillsim/physics/verlet_pairs.h"

namespace tillsim {

// The OpenMP thread count of the calling thread's parallel regions set to `threads` (0: left as
// it is) while the scope lasts, so that a backend's choice does not leak into the rest of the
// program.
class OmpThreadScope {
 public:
  explicit OmpThreadScope(int threads);
  ~OmpThreadScope();
  OmpThreadScope(const OmpThreadScope&) = delete;
  OmpThreadScope& operator=(const OmpThreadScope&) = delete;

 private:
  int saved_ = 0;  // the count before, 0 when unchanged
};

class CpuBackend final : public Backend {
 public:
  // memory_limit_bytes: host memory upload() may allocate (0: MemAvailable of /proc/meminfo);
  // threads: OpenMP threads of its loops (0: OpenMP's default).
  explicit CpuBackend(uint64_t memory_limit_bytes = 0, int threads = 0)
      : memory_limit_bytes_(memory_limit_bytes), threads_(threads) {}
  // memory_limit_bytes, threads, neighbour_list and skin of `o` (check_backend_options first).
  explicit CpuBackend(const BackendOptions& o)
      : memory_limit_bytes_(o.memory_limit_bytes),
        threads_(o.threads),
        verlet_(o.neighbour_list == BackendOptions::NeighbourList::Verlet),
        skin_(o.skin) {}
  std::string name() const override { return "cpu"; }
  std::string description() const override;
  void upload(const State& s) override;
  void download(State& s) override;
  void advance(int64_t steps) override;
  BackendStatus status() override;
  void set_params(const SimParams& p) override;
  bool supports_fluid() const override { return true; }
  WatchdogReport check(const SimParams& p, const WatchdogLimits& lim) override;  // src/watchdog.cpp

  // Stages of one step, public for tests.
  void integrate_first_half();
  void sort_and_bin();
  // The contact search before compute_contacts: the cell walk sorts and bins every step; the
  // Verlet list sorts, bins and rebuilds only when a grain has moved more than half the skin
  // since the last build, when it has no list, or when `force` (physics/verlet_list.h).
  void prepare_contacts(bool force);
  // then_kick: each grain's second half kick (finish_kick) right after its force sum, in the
  // same loop (the Verlet list's pair passes only; the caller kicks the top wall).
  void compute_contacts(Real dt, bool then_kick = false);
  void integrate_second_half();
  // Fluid stage (params.fluid.enabled), in this order every n_dem steps; fluid_forces every step.
  void fluid_grain_to_grid(bool first);  // porosity, dphi/dt, vbar, k per cell (gather over grains)
  void fluid_solve();                    // source term, Jacobi sweeps to the tolerance, grad p
  void fluid_forces();                   // f += -V grad p_total - rho_f V g per grain

  // Verlet list builds since upload() (0 with the cell walk).
  int64_t neighbour_list_builds() const { return list_builds_; }
  // The Verlet list's contacts one grain at a time (gather_contacts_listed, every pair evaluated
  // by both grains, the history in the columns) instead of the two pair passes (verlet_pairs.h):
  // the reference of their bits, for tests; set before upload().
  void use_per_grain_gather(bool on) { per_grain_reference_ = on; }

 private:
  uint64_t memory_limit_bytes_ = 0;
  int threads_ = 0;
  SimParams params_{};
  CellGrid grid_{};
  GrainStorage g_;
  double t_ = 0;  // the clock, s (physics/clock.h)
  int64_t step_ = 0;
  uint32_t max_seen_ = 0;
  int64_t since_compact_ = 0;  // sorts since the history was last compacted
  CellSort sort_;

  // The Verlet list (neighbour_list = verlet): candidates in CSR form, positions at the build.
  bool verlet_ = false;
  double skin_ = 0.1;   // fraction of the largest diameter
  Real half_skin_ = 0;  // m
  bool list_valid_ = false;
  int64_t list_builds_ = 0;
  VerletList list_;
  // The list's pairs and per-entry history (the pair passes, VerletPairs), made with the list;
  // while pairs_.history_in_list the entries hold the history and the columns are written from
  // them only before a sort and at a download (store_history).
  VerletPairs pairs_;
  bool per_grain_reference_ = false;
  void rebuild_list();                              // the history to the columns, sort, bin and build
  void store_history();                             // the columns from the entries (nothing when they hold it)
  void top_wall_first_half();                       // the top wall's half kick and drift
  std::vector<Real> wall_fz_by_id_, wall_partial_;  // the wall force's terms by id, chunk sums

  // Fluid grid (cells in C order [nz][ny][nx]) and per-grain fluid force (slot order).
  FluidView fluid_view();
  void fluid_gradients();
  bool fluid_on_ = false;
  FluidGrid fgrid_{};
  FluidCells cells_;
  std::vector<Real> ffx_, ffy_, ffz_;
  FluidSolveLog fluid_log_;
};

}  // namespace tillsim
