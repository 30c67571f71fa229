// Several runs in one process ("an ensemble"): each member is a whole Run (its snapshots, status
// file, run log, lock, stop rules, watchdog, wall-clock limit and --continue), and the ensemble
// advances every live member in turn, one chunk of steps each per round. A member that ends or
// fails drops out alone; the others go on. Members share nothing but the process, so each one's
// outputs are those of its run alone on the same backend.
#pragma once
#include <memory>
#include <string>
#include <vector>

#include "tillsim/driver.h"

namespace tillsim {

class Run;

// How one member ended.
struct MemberResult {
  std::string name;       // meta/name
  std::string input;      // the member's input file, as given
  RunSummary summary;     // valid unless failed
  bool failed = false;    // the run failed (RunError, the disk, memory): its status says "failed: ..."
  bool internal = false;  // ... through a bug (any other exception)
  std::string failure;    // what ended a failed member
};

class Ensemble {
 public:
  // Reads and checks every member's input, refuses two members of one name in one output
  // folder, then makes each member's Run (backend, lock, output claim) and checks that the
  // members on the CPU backend fit the host's memory together (check_cpu_memory_total): throws
  // InputError or RunError naming the member (or the total) before any member writes an output
  // (the locks of those made are released).
  explicit Ensemble(const std::vector<RunOptions>& members);
  ~Ensemble();
  Ensemble(const Ensemble&) = delete;
  Ensemble& operator=(const Ensemble&) = delete;

  // Starts every member, then advances the live ones in rounds until none is left; each
  // member's end, in the order given. A member's failure is reported on stderr in one line
  // naming it and ends that member only.
  std::vector<MemberResult> run();

 private:
  struct Member;
  // One chunk of every live member: each plans its chunk, the backends step, each checks its
  // chunk. Returns whether any member is still running.
  bool advance_round();
  // Every live member's backend advanced by its planned steps: the one place the members' steps
  // are taken (a backend that steps several states in one launch replaces this loop).
  void advance_backends();
  // f(member's run), a failure ending that member alone.
  template <class F>
  void guarded(Member& m, F&& f);

  std::vector<Member> members_;
};

// The exit status of `tillsim run` for an ensemble (README "Exit status"): kExitInternal when a
// member hit a bug, else kExitRunFailed when any failed, else 128 + N when a signal N stopped
// one, else kExitWallLimit when one stopped at --max-wall, else 0 (every member finished, by this
// run or an earlier one).
int ensemble_exit_status(const std::vector<MemberResult>& results);

}  // namespace tillsim
