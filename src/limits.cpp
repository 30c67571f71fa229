#include "tillsim/limits.h"

#include <sys/resource.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>
#include <string>

#include "tillsim/error.h"
#include "tillsim/grain_fields.h"
#include "tillsim/physics/verlet_list.h"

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

// Bytes of the contact cell grid: cell start and end, and the per-cell scratch of the sort.
uint64_t contact_grid_bytes(uint64_t contact_cells) { return 2 * 4 * contact_cells + 4 * (contact_cells + 1); }

std::string gib(uint64_t b) {
  std::ostringstream m;
  m.precision(3);
  m << double(b) / double(1ull << 30) << " GiB";
  return m.str();
}

// A "Key:  123 kB" line of /proc/self/status, bytes; 0 when absent.
uint64_t proc_status_bytes(const std::string& key) {
  std::ifstream f("/proc/self/status");
  std::string line;
  while (std::getline(f, line))
    if (line.compare(0, key.size() + 1, key + ":") == 0) {
      std::istringstream v(line.substr(key.size() + 1));
      uint64_t kb = 0;
      v >> kb;
      return kb * 1024;
    }
  return 0;
}

// The first number of a file (a cgroup's memory.max, memory.current, ...); false when it is not
// there or says "max".
bool read_number(const std::string& path, uint64_t& out) {
  std::ifstream f(path);
  std::string s;
  if (!(f >> s) || s.empty() || s.find_first_not_of("0123456789") != std::string::npos) return false;
  out = std::stoull(s);
  return true;
}

// Room left under the memory limits of this process's cgroup and its parents (v2: memory.max
// less memory.current; v1: memory.limit_in_bytes less memory.usage_in_bytes); false when none.
bool cgroup_room(uint64_t& room) {
  std::ifstream f("/proc/self/cgroup");
  std::string line;
  bool found = false;
  while (std::getline(f, line)) {
    const size_t a = line.find(':'), b = line.find(':', a + 1);
    if (a == std::string::npos || b == std::string::npos) continue;
    const std::string controllers = line.substr(a + 1, b - a - 1);
    std::string path = line.substr(b + 1);
    const bool v2 = controllers.empty();
    if (!v2 && controllers.find("memory") == std::string::npos) continue;
    const std::string root = v2 ? "/sys/fs/cgroup" : "/sys/fs/cgroup/memory";
    const char* max_name = v2 ? "/memory.max" : "/memory.limit_in_bytes";
    const char* used_name = v2 ? "/memory.current" : "/memory.usage_in_bytes";
    for (;;) {  // this cgroup, then each parent up to the root
      uint64_t max = 0, used = 0;
      if (read_number(root + path + max_name, max) && max < (uint64_t(1) << 60)) {
        read_number(root + path + used_name, used);
        const uint64_t r = max > used ? max - used : 0;
        room = found ? std::min(room, r) : r;
        found = true;
      }
      if (path.empty() || path == "/") break;
      const size_t slash = path.find_last_of('/');
      path = slash == 0 || slash == std::string::npos ? "/" : path.substr(0, slash);
    }
  }
  return found;
}

// Room left under a resource limit (soft), given what the process uses of it now.
void rlimit_room(int resource, uint64_t used, const char* name, HostMemory& best) {
  struct rlimit rl;
  if (getrlimit(resource, &rl) != 0 || rl.rlim_cur == RLIM_INFINITY) return;
  const uint64_t lim = uint64_t(rl.rlim_cur);
  const uint64_t room = lim > used ? lim - used : 0;
  if (best.bytes == 0 || room < best.bytes) best = HostMemory{room, name};
}

}  // namespace

uint64_t verlet_list_bytes(uint64_t n) {
  const uint64_t R = sizeof(Real);
  // Per candidate: partner and mirror, the pair passes' touching bits, history row, force, torque.
  const uint64_t per_candidate = 4 + 4 + 1 + 3 * sizeof(Vec3);
  // Per grain: x0, the wall term by id, the owned suffix, the walls' touching bits and rows.
  const uint64_t per_grain = 3 * R + R + 4 + uint64_t(kMaxWalls) * (1 + sizeof(Vec3));
  return (n + 1) * 4 + n * (per_grain + uint64_t(kVerletRoomPerGrain) * per_candidate) +
         verlet_sum_chunks(uint32_t(n)) * R;
}

uint64_t cpu_backend_bytes(uint64_t n, int32_t max_contacts, uint64_t contact_cells, uint64_t fluid_cells,
                           bool verlet) {
  return n * per_grain_bytes(max_contacts) + contact_grid_bytes(contact_cells) + 13 * sizeof(Real) * fluid_cells +
         (verlet ? verlet_list_bytes(n) : 0);
}

uint64_t contact_cell_count(const State& s, const BackendOptions& o) {
  const Real r_max = largest_radius(s);
  const bool verlet = o.neighbour_list == BackendOptions::NeighbourList::Verlet;
  const double width = std::max(2.0 * double(r_max) * (verlet ? 1.0 + o.skin : 1.0), 1e-300);
  uint64_t cells = 1;
  for (Real L : {s.params.domain.length.x, s.params.domain.length.y, s.params.domain.length.z})
    cells *= uint64_t(std::max(1.0, std::min(std::floor(double(L) / width), 2048.0)));
  return cells;
}

uint64_t fluid_cell_count(const State& s) {
  const FluidParams& f = s.params.fluid;
  return f.enabled ? uint64_t(std::max(f.nx, 0)) * uint64_t(std::max(f.ny, 0)) * uint64_t(std::max(f.nz, 0)) : 0;
}

HostMemory host_memory_available(uint64_t limit) {
  if (limit > 0) return HostMemory{limit, "--memory-limit"};
  HostMemory best;
  {
    std::ifstream f("/proc/meminfo");
    std::string key, unit;
    uint64_t kb = 0;
    while (f >> key >> kb >> unit)
      if (key == "MemAvailable:") {
        best = HostMemory{kb * 1024, "MemAvailable of /proc/meminfo"};
        break;
      }
  }
  rlimit_room(RLIMIT_AS, proc_status_bytes("VmSize"), "RLIMIT_AS (ulimit -v)", best);
  rlimit_room(RLIMIT_DATA, proc_status_bytes("VmData"), "RLIMIT_DATA (ulimit -d)", best);
  uint64_t room = 0;
  if (cgroup_room(room) && (best.bytes == 0 || room < best.bytes)) best = HostMemory{room, "the cgroup's memory.max"};
  return best;
}

uint64_t available_host_memory(uint64_t limit) { return host_memory_available(limit).bytes; }

void check_cpu_memory(const State& s, uint64_t available, const BackendOptions& o) {
  check_cpu_memory(s, HostMemory{available, "the limit given"}, "", o);
}

namespace {
bool verlet_of(const BackendOptions& o) { return o.neighbour_list == BackendOptions::NeighbourList::Verlet; }
}  // namespace

uint64_t cpu_state_bytes(const State& s, const BackendOptions& o) {
  return cpu_backend_bytes(s.grains.size(), s.params.max_contacts, contact_cell_count(s, o), fluid_cell_count(s),
                           verlet_of(o));
}

void check_cpu_memory(const State& s, const HostMemory& available, const std::string& where,
                      const BackendOptions& o) {
  if (available.bytes == 0) return;
  const uint64_t n = s.grains.size();
  const bool verlet = verlet_of(o);
  const uint64_t cells = contact_cell_count(s, o);
  const uint64_t fcells = fluid_cell_count(s);
  const uint64_t need = cpu_backend_bytes(n, s.params.max_contacts, cells, fcells, verlet);
  if (need <= available.bytes) return;
  const uint64_t fixed = cpu_backend_bytes(0, s.params.max_contacts, cells, fcells, verlet);
  const uint64_t per = cpu_backend_bytes(1, s.params.max_contacts, 0, 0, verlet) - contact_grid_bytes(0);
  uint64_t fit = available.bytes > fixed ? (available.bytes - fixed) / per : 0;
  while (fit > 0 && cpu_backend_bytes(fit, s.params.max_contacts, cells, fcells, verlet) > available.bytes) --fit;
  const bool grid_dominates = contact_grid_bytes(cells) > need / 2;
  std::ostringstream m;
  if (!where.empty()) m << where << ": ";
  m << "not enough memory: the CPU backend needs " << gib(need) << " (" << need << " bytes) for " << n
    << " grains (max_contacts " << s.params.max_contacts << ", " << cells << " contact cells"
    << (fcells ? ", " + std::to_string(fcells) + " fluid cells" : "") << (verlet ? ", the Verlet list" : "")
    << "), but only " << gib(available.bytes) << " ("
    << available.bytes << " bytes) are available (" << available.limit << "): ";
  if (grid_dominates)  // the box, not the grain count: fewer grains would not help
    m << "the contact cell grid (cells of 2 r_max over domain/length) takes " << gib(contact_grid_bytes(cells))
      << ": use a smaller domain or larger grains";
  else
    m << "at most " << fit << " grains fit; use fewer grains, a smaller max_contacts, or a machine with more memory";
  throw RunError(m.str());
}

namespace {

// The members' total against `available` bytes: `backends` ("CPU backends"), `memory` ("memory"),
// `where` ("are available (RLIMIT_AS)"), as check_cpu_memory_total's message.
void check_total(const std::vector<MemoryNeed>& members, uint64_t available, const std::string& memory,
                 const std::string& backends, const std::string& where) {
  if (available == 0 || members.size() < 2) return;
  uint64_t total = 0;
  const MemoryNeed* largest = &members.front();
  for (const MemoryNeed& m : members) {
    total += m.bytes;
    if (m.bytes > largest->bytes) largest = &m;
  }
  if (total <= available) return;
  // Any k members fit when k times the largest does (each alone fits: checked before).
  const uint64_t fit = std::max<uint64_t>(available / std::max<uint64_t>(largest->bytes, 1), 1);
  std::ostringstream m;
  m << members.size() << " members (" << members.front().where << ", ...): not enough " << memory << ": their "
    << backends << " need " << gib(total) << " (" << total << " bytes) together, but only " << gib(available) << " ("
    << available << " bytes) " << where << "; the largest, " << largest->where << ", needs " << gib(largest->bytes)
    << ": run fewer members per process (at most " << fit << " of this size)";
  throw RunError(m.str());
}

}  // namespace

void check_cuda_memory_total(const std::vector<MemoryNeed>& members, uint64_t free_bytes, int device) {
  check_total(members, free_bytes, "device memory", "CUDA backends",
              "are free on CUDA device " + std::to_string(device) + " (cudaMemGetInfo)");
}

void check_cpu_memory_total(const std::vector<MemoryNeed>& members, const HostMemory& available) {
  check_total(members, available.bytes, "memory", "CPU backends", "are available (" + available.limit + ")");
}

}  // namespace tillsim
