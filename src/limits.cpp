#include "tillsim/limits.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>
#include <string>

#include "tillsim/error.h"
#include "tillsim/grain_fields.h"

namespace tillsim {

namespace {

// Per grain: every field of the table (grain_fields.h; GrainStorage), counted twice (a bound that
// covers the reorder and compaction scratch, one Real and one u32 array, and the driver's State),
// the sort's 3 u32 arrays, the per-grain fluid force (3 Real); per history slot a partner (u32) and
// delta_t (3 Real), one table (updated in place).
uint64_t per_grain_bytes(int32_t max_contacts) {
  const uint64_t R = sizeof(Real);
  uint64_t fields = 0;
  for (const GrainFieldInfo& f : kGrainFields) fields += f.bytes;
  const uint64_t slot = 4 + 3 * R;
  return 2 * fields + 3 * 4 + 3 * R + uint64_t(std::max(max_contacts, 1)) * slot;
}

std::string gib(uint64_t b) {
  std::ostringstream m;
  m.precision(3);
  m << double(b) / double(1ull << 30) << " GiB";
  return m.str();
}

}  // namespace

uint64_t cpu_backend_bytes(uint64_t n, int32_t max_contacts, uint64_t contact_cells, uint64_t fluid_cells) {
  return n * per_grain_bytes(max_contacts) + 2 * 4 * contact_cells + 4 * (contact_cells + 1) +
         13 * sizeof(Real) * fluid_cells;
}

uint64_t available_host_memory(uint64_t limit) {
  if (limit > 0) return limit;
  std::ifstream f("/proc/meminfo");
  std::string key;
  uint64_t kb = 0;
  std::string unit;
  while (f >> key >> kb >> unit)
    if (key == "MemAvailable:") return kb * 1024;
  return 0;
}

void check_cpu_memory(const State& s, uint64_t available) {
  if (available == 0) return;
  const uint64_t n = s.grains.size();
  Real r_max = 0;
  for (Real r : s.grains.radius) r_max = std::max(r_max, r);
  const double width = std::max(2.0 * double(r_max), 1e-300);
  uint64_t cells = 1;
  for (Real L : {s.params.domain.length.x, s.params.domain.length.y, s.params.domain.length.z})
    cells *= uint64_t(std::max(1.0, std::min(std::floor(double(L) / width), 2048.0)));
  const FluidParams& f = s.params.fluid;
  const uint64_t fcells =
      f.enabled ? uint64_t(std::max(f.nx, 0)) * uint64_t(std::max(f.ny, 0)) * uint64_t(std::max(f.nz, 0)) : 0;
  const uint64_t need = cpu_backend_bytes(n, s.params.max_contacts, cells, fcells);
  if (need <= available) return;
  const uint64_t fixed = cpu_backend_bytes(0, s.params.max_contacts, cells, fcells);
  const uint64_t fit = available > fixed ? (available - fixed) / per_grain_bytes(s.params.max_contacts) : 0;
  std::ostringstream m;
  m << "not enough memory: the CPU backend needs " << gib(need) << " for " << n << " grains (max_contacts "
    << s.params.max_contacts << ", " << cells << " contact cells"
    << (fcells ? ", " + std::to_string(fcells) + " fluid cells" : "") << "), but only " << gib(available)
    << " are available: at most " << fit
    << " grains fit; use fewer grains, a smaller max_contacts, or a machine with more memory";
  throw RunError(m.str());
}

}  // namespace tillsim
