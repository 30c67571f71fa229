#include "tillsim/run/output_schedule.h"

#include <algorithm>
#include <cmath>

namespace tillsim {

OutputSchedule::OutputSchedule(double t, double dt, double file_dt)
    : dt_(dt), file_dt_(file_dt), next_k_(int64_t(std::ceil((t + 0.5 * dt) / file_dt))) {}

int64_t OutputSchedule::first_file_index(int64_t file_index, double t, double dt, double file_dt) {
  while (double(file_index) * file_dt < t + 0.5 * dt) ++file_index;
  return file_index;
}

double OutputSchedule::next_stop(double t_end) const { return std::min(double(next_k_) * file_dt_, t_end); }

void OutputSchedule::advance(double t) {
  if (t >= double(next_k_) * file_dt_ - 0.5 * dt_) ++next_k_;
}

}  // namespace tillsim
