// The backend contract: a coarse interface at the level of step stages. Both the CPU and the CUDA
// backend run the same host+device physics functions (include/tillsim/physics/).
#pragma once
#include <memory>
#include <string>

#include "tillsim/backend_options.h"
#include "tillsim/grain_sums.h"
#include "tillsim/physics/cell_grid.h"
#include "tillsim/state.h"
#include "tillsim/watchdog.h"

namespace tillsim {

// Scalars a driver reads between steps (cheap: no grain arrays move).
struct BackendStatus {
  TopWall top;       // top wall state after the last step
  double t = 0;      // simulated time, s (the double clock, physics/clock.h)
  int64_t step = 0;  // steps since t = 0
  uint32_t max_contacts_seen = 0;
  // Pore-pressure stage (params.fluid): fluid steps taken by this backend since upload, fluid
  // steps whose Jacobi solve did not converge (total since upload, and in a row now), and the
  // sweeps and scaled residual of the last solve.
  int64_t fluid_steps = 0;
  int64_t fluid_unconverged_total = 0;
  int32_t fluid_unconverged_run = 0;
  int32_t fluid_iterations = 0;
  Real fluid_residual = 0;
};

class Backend {
 public:
  virtual ~Backend() = default;
  // Short name ("cpu", "cuda") and a one-line description of the hardware used.
  virtual std::string name() const = 0;
  virtual std::string description() const = 0;

  // Copy a whole state in (grains in id order) / out (back in id order). upload() validates
  // nothing: callers pass a validated state.
  virtual void upload(const State& s) = 0;
  virtual void download(State& s) = 0;

  // upload(s) of a state read from the file `path` (load_run_input): its grains and history are
  // the file's, its other parts may carry the run's options (the time step, the end time). The
  // default uploads `s`; a backend whose grains are spread over processes has each of them read
  // its own grains from the file.
  virtual void upload_from_file(const State& s, const std::string& path);

  // The backend's state as the snapshot file `path`, written atomically: the bytes write_state
  // writes for the state download() gives. The grains and their history come from the backend,
  // everything else from `s`, whose top wall and clock are first set as download() sets them (its
  // grains may be left as they were). Throws RunError naming `path` when the file cannot be
  // written. With the fluid the file holds each grain's vertical contact load (fluid/grain_load,
  // vertical_contact_load). The default downloads into `s` and calls write_state; a backend whose
  // grains are spread over processes writes them from where they are, without gathering them in
  // one place.
  virtual void write_snapshot(State& s, const std::string& path);

  // Advance `steps` time steps. Throws RunError when a grain exceeds max_contacts.
  virtual void advance(int64_t steps) = 0;
  virtual BackendStatus status() = 0;

  // True when the backend runs the pore-pressure stage (params.fluid.enabled); a backend without it
  // must not be given a state with the fluid enabled (the driver checks).
  virtual bool supports_fluid() const { return false; }

  // Watchdog (src/watchdog.cpp): a cheap health scan of the current state (non-finite values,
  // grains outside the domain or moving more than lim.step_fraction of their radius per step,
  // overlaps above lim.overlap_fraction, the top wall outside the domain); the first problem, or
  // an ok() report. `p` are the run's parameters. The default downloads and scans on the host; a
  // backend whose grains are spread over processes scans each process's own and reduces their
  // findings to the report one process gives (src/watchdog_scan.h).
  virtual WatchdogReport check(const SimParams& p, const WatchdogLimits& lim);

  // The sums over the grains that the run log and the stop criterion's rest test report
  // (GrainSums: exact, so of any order the same bits); `s` is the run's state, whose parameters
  // they use. The default downloads into `s` (no second copy of the grains: a run's state holds
  // them anyway) and sums on the host; a backend whose grains are spread over processes sums each
  // process's own and adds the sums, gathering no grain and leaving `s` as it is.
  virtual GrainSums grain_sums(State& s);

  // Change the end-of-run independent parameters of an uploaded state (e.g. top-wall mode).
  virtual void set_params(const SimParams& p) = 0;
};

// "cpu", "cuda" or "auto" (CUDA when compiled in and a usable device, options.device, exists,
// else CPU), made with `options` (each backend takes the parts it has). Throws RunError with the
// reason when the requested backend is unavailable.
std::unique_ptr<Backend> make_backend(const std::string& kind, const BackendOptions& options = {});

// Cell grid for the contact search: cells at least 2 * r_max wide. Throws InputError when a
// periodic axis is shorter than three cells.
CellGrid make_cell_grid(const SimParams& p, Real r_max);

// The contact grid of a backend: make_cell_grid, or with the Verlet list (verlet) cells at least
// 2 r_max (1 + skin) wide, whose InputError then names --skin and --neighbour-list cells.
CellGrid make_contact_grid(const SimParams& p, Real r_max, bool verlet, double skin);

// Message for a grain that exceeded max_contacts.
std::string contact_overflow_message(uint32_t grain_id, uint32_t count, int32_t max_contacts, int64_t step);

}  // namespace tillsim
