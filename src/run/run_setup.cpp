// The start of a run: its input read and checked, and its backend.
#include <cstdio>
#include <string>

#include "tillsim/error.h"
#include "tillsim/fluid.h"
#include "tillsim/format.h"
#include "tillsim/limits.h"
#include "mpi/slab_layout.h"
#include "tillsim/run.h"
#include "tillsim/timestep.h"
#include "tillsim/validate.h"

namespace tillsim {

namespace {

std::string num(double v) {  // enough digits to tell 0.1 from 0.100000022
  char b[32];
  std::snprintf(b, sizeof b, "%.9g", v);
  return b;
}

// --t-end on a state whose step dt is known: no earlier than the state's time, up to the last
// step's overshoot (a snapshot taken at the end of a run lies up to one step past its t_end),
// and on a fresh input at least one step after its time.
void apply_t_end(State& s, double t_end, const std::string& where) {
  const double t = double(s.time.t), dt = double(s.params.dt);
  if (t_end + 1.5 * dt < t)
    throw InputError(where + ": --t-end " + num(t_end) + " s is before the snapshot's time time/t = " + num(t) +
                     " s (by more than a step of " + num(dt) + " s): use a later --t-end");
  const double file_t_end = double(s.time.t_end);
  s.time.t_end = t_end;
  // A snapshot at its end is a finished run (nothing to do, exit 0); a fresh input has no end.
  if (is_fresh_input(s) && at_end_time(s))
    throw InputError(where + ": --t-end " + num(t_end) +
                     " s leaves no step to run from the input's time time/t = " + num(t) + " s (dt = " + num(dt) +
                     " s): give a later --t-end (the run's end time, s) or leave it "
                     "out for the file's time/t_end = " +
                     num(file_t_end) + " s");
}

}  // namespace

State load_run_input(const RunOptions& opt) {
  State s = read_state_unvalidated(opt.input);
  validate_state(s, opt.input);  // first: a bad radius is named as such, not as a bad automatic dt
  choose_time_step(s, opt.force, opt.input);
  check_fluid_coupling(s, opt.input, opt.force);
  check_chebyshev_floor(s, opt.input);
  if (opt.t_end) apply_t_end(s, *opt.t_end, opt.input);
  validate_state(s, opt.input);
  return s;
}

std::unique_ptr<Backend> choose_backend(const RunOptions& opt, const State& s) {
  const std::string undecomposable = decomposition_problem(s, opt.backend_options, opt.input);
  if (!undecomposable.empty()) throw InputError(undecomposable);
  std::unique_ptr<Backend> backend = make_backend(opt.backend, opt.backend_options);
  if (s.params.fluid.enabled && !backend->supports_fluid()) {
    // Both backends have one; a future backend without it falls back to the CPU under auto.
    if (opt.backend != "auto")
      throw RunError("the " + backend->name() +
                     " backend has no pore-pressure stage (fluid/enabled = 1): "
                     "use --backend cpu");
    backend = make_backend("cpu", opt.backend_options);
  }
  if (backend->name() == "cpu")  // before anything is allocated, naming the file and the limit
    check_cpu_memory(s, host_memory_available(opt.backend_options.memory_limit_bytes), opt.input,
                     opt.backend_options);
  return backend;
}

}  // namespace tillsim
