#include "tillsim/run/output_schedule.h"

#include <algorithm>
#include <cmath>

namespace tillsim {

OutputSchedule::OutputSchedule(double t, double dt, double file_dt)
    : dt_(dt), file_dt_(file_dt), next_k_(first_multiple_after(t + 0.5 * dt, file_dt)) {}

int64_t OutputSchedule::first_multiple_after(double target, double file_dt) {
  // The quotient, corrected for the rounding of the division and the product (at most a step or
  // two each way while k < 2^53, which validate_state guarantees): O(1) work at any t.
  double k = std::max(0.0, std::ceil(target / file_dt));
  while (k > 0 && (k - 1) * file_dt >= target) k -= 1;
  while (k * file_dt < target) k += 1;
  return int64_t(k);
}

int64_t OutputSchedule::first_file_index(int64_t file_index, double t, double dt, double file_dt) {
  return std::max(file_index, first_multiple_after(t + 0.5 * dt, file_dt));
}

double OutputSchedule::next_stop(double t_end) const { return std::min(double(next_k_) * file_dt_, t_end); }

void OutputSchedule::advance(double t) {
  if (t >= double(next_k_) * file_dt_ - 0.5 * dt_) ++next_k_;
}

}  // namespace tillsim
