// The output schedule: snapshots fall on the multiples k * file_dt of simulated time (s), whatever
// the file numbers. A snapshot off that grid (a wall-limit or signal stop, an end time between two
// outputs) takes the next file number but does not move the schedule, or the run continued from
// it would skip one output time.
#pragma once
#include <cstdint>

namespace tillsim {

class OutputSchedule {
 public:
  // Starting at time t with step dt and interval file_dt (all s): the first output is the first
  // multiple of file_dt after t + dt/2. k counts on from there (it is not recomputed from t: with
  // file_dt < 1.5 dt an output lands up to a step late, within half a step of the next multiple).
  OutputSchedule(double t, double dt, double file_dt);

  // The file index a run starting at time t numbers on from: `file_index` (the snapshot's own),
  // at least the index of the first output time after t (an input written with file_index 0 at
  // t > 0). The numbers only name files; next_k() is the schedule.
  static int64_t first_file_index(int64_t file_index, double t, double dt, double file_dt);
  // The smallest k >= 0 with k * file_dt >= target (s), computed, not counted up to: a snapshot
  // at t = 1e12 s with file_dt = 1e-3 s costs no more than one at t = 0. Needs target / file_dt
  // below 2^53 (validate_state refuses files beyond it).
  static int64_t first_multiple_after(double target, double file_dt);

  // Where the next stretch of steps ends: the next output time, or t_end when that comes first (s).
  double next_stop(double t_end) const;
  // Whether time t is at the stretch end t_next (within half a step): a snapshot is due.
  bool reached(double t, double t_next) const { return t >= t_next - 0.5 * dt_; }
  // After a stretch ending at time t: on to the next multiple once t reached the current one.
  void advance(double t);
  int64_t next_k() const { return next_k_; }

 private:
  double dt_, file_dt_;  // s
  int64_t next_k_;
};

}  // namespace tillsim
