// Memory limits: what a run needs is computed before anything is allocated, and a run that does
// not fit is refused with the figures (bytes needed and available, which limit) and the fix.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "tillsim/backend_options.h"
#include "tillsim/state.h"

namespace tillsim {

// Bytes of the Verlet list of n grains on the CPU backend: offsets, positions at the build, the
// wall force's terms by id, the pair passes' per-grain wall rows and kVerletRoomPerGrain
// candidates per grain with their pair entries (physics/verlet_list.h, verlet_pairs.h).
uint64_t verlet_list_bytes(uint64_t n_grains);

// Bytes the CPU backend allocates for n grains with max_contacts history slots each (one history
// table, sort scratch), the contact cell grid, a fluid grid of fluid_cells cells and, with
// `verlet`, the Verlet list.
uint64_t cpu_backend_bytes(uint64_t n_grains, int32_t max_contacts, uint64_t contact_cells, uint64_t fluid_cells,
                           bool verlet = false);

// Cells of the contact grid the backends build for s (make_contact_grid: 2 r_max wide, or
// 2 r_max (1 + skin) with the Verlet list of `o`, at most 2048 per axis): set by the domain, not
// by the grain count.
uint64_t contact_cell_count(const State& s, const BackendOptions& o = {});

// Cells of the pore-fluid grid of s (0 when the fluid is off).
uint64_t fluid_cell_count(const State& s);

// Bytes the CPU backend with options `o` allocates for s (cpu_backend_bytes of its grains, grids
// and list).
uint64_t cpu_state_bytes(const State& s, const BackendOptions& o = {});

// Memory this process may still allocate and what bounds it.
struct HostMemory {
  uint64_t bytes = 0;  // 0: unknown (no check)
  std::string limit;   // "--memory-limit", "MemAvailable of /proc/meminfo", "RLIMIT_AS (ulimit -v)", ...
};

// `limit` (BackendOptions::memory_limit_bytes, for tests and batch systems) when non-zero; else
// the least of MemAvailable, the room under RLIMIT_AS and RLIMIT_DATA (less what the process
// maps now) and the room under the cgroup's memory limit (v2 memory.max or v1, parents included).
HostMemory host_memory_available(uint64_t limit);
uint64_t available_host_memory(uint64_t limit);  // host_memory_available(limit).bytes

// Throws RunError when the CPU backend for `s` needs more than `available` bytes (0: unknown):
// "FILE: not enough memory: the CPU backend needs 12.3 GiB (...) for 50000000 grains (max_contacts
// 24, ... contact cells), but only 8 GiB (...) are available (RLIMIT_AS (ulimit -v)): at most
// 32000000 grains fit; ...", with the fix: a smaller domain or larger grains when the contact cell
// grid takes most of it. `where`: the input file ("" for none).
// `o`: the backend's options (the Verlet list counts).
void check_cpu_memory(const State& s, const HostMemory& available, const std::string& where,
                      const BackendOptions& o = {});
void check_cpu_memory(const State& s, uint64_t available, const BackendOptions& o = {});

// What one member of an ensemble needs: bytes, and the member (its input file).
struct MemoryNeed {
  std::string where;
  uint64_t bytes = 0;
};

// Throws RunError when the CPU backends of several members of one process together need more
// than `available` (0: unknown): "3 members (a.bin, ...): not enough memory: their CPU backends
// need 1.5 GiB (...) together, but only 1 GiB (...) are available (RLIMIT_AS (ulimit -v)); the
// largest, b.bin, needs 0.6 GiB: run fewer members per process (at most 1 of this size)". Each
// member alone is checked by check_cpu_memory.
void check_cpu_memory_total(const std::vector<MemoryNeed>& members, const HostMemory& available);

// The same for the CUDA backends of several members on one device against what is free there:
// "2 members (a.bin, ...): not enough device memory: their CUDA backends need 90 GiB (...)
// together, but only 79 GiB (...) are free on CUDA device 0 (cudaMemGetInfo); the largest, ...:
// run fewer members per process (at most 1 of this size)". free_bytes 0: no check.
void check_cuda_memory_total(const std::vector<MemoryNeed>& members, uint64_t free_bytes, int device);

}  // namespace tillsim
