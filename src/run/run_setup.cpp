// The start of a run: its input read and checked, and its backend.
#include <string>

#include "tillsim/error.h"
#include "tillsim/format.h"
#include "tillsim/run.h"
#include "tillsim/timestep.h"
#include "tillsim/validate.h"

namespace tillsim {

State load_run_input(const RunOptions& opt) {
  State s = read_state_unvalidated(opt.input);
  if (opt.t_end) s.time.t_end = Real(*opt.t_end);
  if (opt.t_end && s.time.t_end < s.time.t)  // (a file's own t_end is checked by validate_state)
    throw InputError(opt.input + ": --t-end " + std::to_string(double(s.time.t_end)) +
                     " is before the snapshot's time " + std::to_string(double(s.time.t)));
  validate_state(s, opt.input);  // first: a bad radius is named as such, not as a bad automatic dt
  choose_time_step(s, opt.force, opt.input);
  validate_state(s, opt.input);
  return s;
}

std::unique_ptr<Backend> choose_backend(const RunOptions& opt, const State& s) {
  std::unique_ptr<Backend> backend = make_backend(opt.backend, opt.backend_options);
  if (s.params.fluid.enabled && !backend->supports_fluid()) {
    // Both backends have one; a future backend without it falls back to the CPU under auto.
    if (opt.backend != "auto")
      throw RunError("the " + backend->name() +
                     " backend has no pore-pressure stage (fluid/enabled = 1): "
                     "use --backend cpu");
    backend = make_backend("cpu", opt.backend_options);
  }
  return backend;
}

}  // namespace tillsim
