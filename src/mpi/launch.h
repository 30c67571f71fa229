// Whether an MPI launcher (mpirun, mpiexec, srun) started this process, and as which of how many,
// from the variables it sets. Plain text parsing, no MPI: a build without MPI needs it too, to
// refuse a start as several processes, each of which would run the whole command alone.
#pragma once
#include <functional>
#include <string>

namespace tillsim {

struct Launch {
  bool by_launcher = false;  // an MPI launcher's variables are set
  int rank = 0;              // this process's rank among them
  int size = 1;              // processes the launcher started (1 when it does not say)
  // Without a launcher's variables: the tasks of the srun step that started this process
  // (SLURM_STEP_NUM_TASKS; rank is then SLURM_PROCID), 0 when not started by srun.
  int srun_tasks = 0;
};

// From the variables of Open MPI (OMPI_COMM_WORLD_RANK, _SIZE), PMI (PMI_RANK, PMI_SIZE, as
// MPICH's hydra and srun --mpi=pmi2 set) and PMIx (PMIX_RANK; the size from srun's
// SLURM_STEP_NUM_TASKS); without those, srun's step (SLURM_STEP_NUM_TASKS, SLURM_PROCID) in
// srun_tasks and rank. `get` looks one up (nullptr: not set). A value that is not a number is
// ignored.
Launch launch_from(const std::function<const char*(const char*)>& get);
// The same from this process's environment.
Launch launch_from_environment();

// Empty for a launch of one process; else the one-line refusal of a build without MPI, which
// would run `size` independent copies of the command.
std::string refusal_without_mpi(const Launch& l);

// Empty unless srun started this process as one of several tasks without PMI or PMIx (srun
// --mpi=none, or a cluster whose default MPI plugin sets nothing): then the one-line refusal, as
// each task would run the whole command as one rank. Either build: the fix named is srun's PMIx
// plugin, with MPI, or a build with MPI first.
std::string refusal_without_pmi(const Launch& l, bool built_with_mpi);

}  // namespace tillsim
