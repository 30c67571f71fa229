#include "tillsim/driver.h"

#include "tillsim/run.h"

namespace tillsim {

RunSummary run_simulation(const RunOptions& opt) { return Run(opt).execute(); }

}  // namespace tillsim
