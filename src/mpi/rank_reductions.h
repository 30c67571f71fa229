// The reductions of what a run reports between snapshots over the ranks of a decomposed run
// (docs/parallel.md): each rank computes its part from its own grains, and these combine the
// parts exactly, so that the result is the one of one rank without any grain moving. Collective.
#pragma once
#include <mpi.h>

#include "tillsim/grain_sums.h"
#include "tillsim/watchdog.h"

namespace tillsim::mpi {

// The sum of the ranks' sums (their exact sums' digits and counts added as integers, the
// highest top the largest), on every rank.
GrainSums sum_over_ranks(MPI_Comm c, const GrainSums& mine);

// The largest of the ranks' values, on every rank.
Real max_over_ranks(MPI_Comm c, Real mine);

// The report of the one rank that has it (`mine` where has_it, exactly one rank), on every rank.
WatchdogReport report_of_the_rank_that_has_it(MPI_Comm c, const WatchdogReport& mine, bool has_it);

}  // namespace tillsim::mpi
