// The CUDA backend: grains stay in device arrays, sorted by cell every step (or, with the Verlet
// list, only at its rebuilds: verlet_stage.cuh), and every stage of the CPU backend runs as a
// kernel calling the same TILLSIM_HD physics. advance(n) launches n steps without synchronising
// and checks for contact (and Verlet list) overflow once at the end.
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <sstream>

#include "cuda_backend.h"
#include "cuda_check.cuh"
#include "device_buffer.cuh"
#include "device_scalars.cuh"
#include "fluid_stage.cuh"
#include "gather_lanes.cuh"
#include "grain_kernels.cuh"
#include "grain_storage.h"
#include "reduce.cuh"
#include "sort_kernels.cuh"
#include "tillsim/error.h"
#include "tillsim/fluid.h"
#include "verlet_stage.cuh"
#include "watchdog.cuh"

namespace tillsim {
namespace gpu {
namespace {

__global__ void probe_kernel() {}

std::string card_description(int device) {
  cudaDeviceProp p{};
  TILLSIM_CUDA_CHECK(cudaGetDeviceProperties(&p, device));
  char mem[64];
  std::snprintf(mem, sizeof mem, "%.1f GiB", double(p.totalGlobalMem) / double(1ull << 30));
  std::ostringstream m;
  m << "CUDA device " << device << ": " << p.name << ", " << mem << ", compute capability " << p.major << "." << p.minor
    << ", " << p.multiProcessorCount << " SMs";
  return m.str();
}

// The device arrays of every field of the table (grain_fields.h), named as in GrainView: two
// buffers of a field the cell sort moves (it gathers set cur_ into set 1 - cur_), one otherwise.
struct DeviceGrains {
#define TILLSIM_GRAIN_DEVICE_BUFFER(m, v, T, unit, sec, comp, file, sort, ...) \
  DeviceBuffer<T> v[grain_buffer_sets(GrainSort::sort)];
  TILLSIM_GRAIN_FIELDS(TILLSIM_GRAIN_DEVICE_BUFFER)
#undef TILLSIM_GRAIN_DEVICE_BUFFER
};

// The buffer of a field that holds moved set `set`.
constexpr int buffer_of(GrainSort sort, int set) { return sort == GrainSort::Moved ? set : 0; }

class CudaBackend final : public Backend {
 public:
  // options.graphs false launches every kernel directly (for timing comparisons).
  explicit CudaBackend(const BackendOptions& options)
      : device_(options.device),
        gather_request_(gather_lanes_requested(options.gather)),
        use_graphs_(options.graphs),
        host_watchdog_(options.watchdog_scan == BackendOptions::WatchdogScan::Host),
        verlet_(options.neighbour_list == BackendOptions::NeighbourList::Verlet),
        skin_(options.skin),
        fluid_(options.fluid_solve) {
    TILLSIM_CUDA_CHECK(cudaSetDevice(device_));
    TILLSIM_CUDA_CHECK(cudaStreamCreateWithFlags(&stream_, cudaStreamNonBlocking));
    description_ = card_description(device_);
  }
  ~CudaBackend() override {
    cudaSetDevice(device_);
    reset_graphs();
    cudaStreamSynchronize(stream_);
    cudaStreamDestroy(stream_);
  }

  std::string name() const override { return "cuda"; }
  std::string description() const override;
  void upload(const State& s) override;
  void download(State& s) override;
  void advance(int64_t steps) override;
  BackendStatus status() override;
  void set_params(const SimParams& p) override;
  // The pore-pressure stage: cuda/fluid_stage.cuh.
  bool supports_fluid() const override { return true; }
  WatchdogReport check(const SimParams& p, const WatchdogLimits& lim) override;  // a device scan (or the host's)

  uint64_t device_bytes() const;
  // The contact gather of the uploaded state: "thread" (one thread per grain) or "laneN" (N lanes
  // per grain), with "(auto)" when chosen by grain count.
  std::string gather_name() const;
  // Run `steps` steps with an event between stages and return the mean time per stage (a table).
  std::string profile(int64_t steps);
  // Verlet list builds since upload() (0 with the cell walk; waits for the stream).
  uint64_t neighbour_list_builds();

 private:
  // Stage boundaries of one step, for profile(); null outside profiling.
  enum Stage {
    kStageIntegrate,
    kStageSort,
    kStageReorder,
    kStageGather,
    kStageWallSum,
    kStageFluidGrid,
    kStageFluidSolve,
    kStageFluidForces,  // zero without the fluid
    kStages
  };
  void mark(int stage);
  void launch_step(bool joined);
  cudaGraphExec_t graph_of_steps(int size);
  void reset_graphs();
  void allocate(uint32_t n, int32_t max_contacts, uint32_t n_cells);
  // Throws RunError naming the need, what is free and the grains that would fit.
  [[noreturn]] void out_of_memory(size_t requested, size_t free_b, size_t total_b, size_t held) const;
  GrainView view(int set);
  DeviceScalars* scalars() { return scalars_.data(); }
  // Sort, move the grains into the other set, gather contacts there (each grain updates its
  // history column in place), sum the wall force.
  void sort_and_contacts(const SimParams& p);
  // The Verlet list's steps 2 and 3 (verlet_stage.cuh): the rebuild its flag asks for, the gather
  // over the list in set cur_ (which does not change), the wall force.
  void verlet_contacts(const SimParams& p);
  // The rebuild, every kernel skipped while the flag is 0: sort, reorder and copy back, counts.
  void verlet_sort_and_count();
  void verlet_upload_build();  // the build at upload, with the candidate buffer sized by it
  void check_list_overflow();
  // Every kHistoryCompactSteps steps: the history columns back in slot order (stream-ordered,
  // between steps or graphs; no host synchronisation).
  void compact_history_after(int64_t steps);
  int64_t since_compact_ = 0;
  void check_overflow();
  // --- contact gather choice (BackendOptions::gather) ---
  static int gather_lanes_requested(BackendOptions::Gather g);  // lanes per grain; 0 = thread, -1 = auto
  int choose_gather_lanes() const;

  int device_;
  int gather_request_ = -1;
  int gather_lanes_ = 0;  // of the uploaded state; 0: one thread per grain
  cudaStream_t stream_ = nullptr;
  std::string description_;
  SimParams params_{};
  CellGrid grid_{};
  uint32_t n_ = 0;
  int32_t max_contacts_ = 0;
  int cur_ = 0;  // which moved set holds the current slot order
  DeviceGrains g_;
  // Contact history: one table, max_contacts rows of n entries, updated in place; slot s of set
  // cur_ owns column g_.h_col[cur_][s] (HistoryColumn). compact_scratch_: one row, for compaction.
  DeviceBuffer<uint32_t> h_partner_;
  DeviceBuffer<Real> h_d_[3];
  DeviceBuffer<Real> compact_scratch_;
  CellSorter sorter_;
  Reducer reducer_;
  DeviceBuffer<DeviceScalars> scalars_;
  DeviceBuffer<uint32_t> max_out_;
  DeviceBuffer<WatchdogWords> watch_;  // check(): the two reduced words
  GrainStorage host_;                  // staging area in id order for upload/download
  // advance() replays joined steps as CUDA graphs of kGraphSteps[0], then kGraphSteps[1] steps
  // (launch latency dominates small systems); one graph per size and starting moved set, rebuilt
  // after upload() and set_params().
  static constexpr int kGraphSizes = 2;
  static constexpr int64_t kGraphSteps[kGraphSizes] = {64, 8};  // even: the moved set returns to where it started
  cudaGraphExec_t graphs_[kGraphSizes][2] = {{nullptr, nullptr}, {nullptr, nullptr}};
  bool use_graphs_ = true;
  bool host_watchdog_ = false;           // check(): the host scan of a download instead of the device scan
  cudaEvent_t* stage_events_ = nullptr;  // kStages + 1 events while profiling
  // The Verlet list (BackendOptions::neighbour_list): skin_ of the largest diameter; host_step_
  // mirrors the device step count (for the fluid's forced rebuilds).
  bool verlet_ = false;
  double skin_ = 0.1;
  Real half_skin_ = 0;  // m
  int64_t host_step_ = 0;
  VerletStage list_;
  FluidStage fluid_;  // the pore-pressure grid and its stage
};

std::string CudaBackend::description() const {
  if (!verlet_) return description_;
  std::ostringstream m;
  m << description_ << ", Verlet list with a skin of " << skin_ << " of the largest diameter";
  return m.str();
}

void CudaBackend::reset_graphs() {
  for (auto& by_set : graphs_)
    for (auto& g : by_set) {
      if (g) cudaGraphExecDestroy(g);
      g = nullptr;
    }
}

void CudaBackend::mark(int stage) {
  if (stage_events_) TILLSIM_CUDA_CHECK(cudaEventRecord(stage_events_[stage], stream_));
}

// One time step. joined: the second half of the previous step runs first, fused into the same
// kernels (the first step of an advance() call has none).
void CudaBackend::launch_step(bool joined) {
  mark(kStageIntegrate);
  launch_top_wall(scalars(), params_, joined, true, stream_);
  if (verlet_) {
    launch_kick_drift_keys_check(view(cur_), params_, grid_, sorter_.id_bits(), joined, sorter_.keys(),
                                 sorter_.slots(), list_.view(), half_skin_ * half_skin_, list_.rebuild_flag(),
                                 stream_);
    // The fluid's grain -> grid step after this step's contacts reads the cell bounds: fresh ones.
    const FluidParams& fp = params_.fluid;
    if (fluid_.enabled() && !fp.fixed_porosity && (host_step_ + 1) % fp.n_dem == 0) list_.force_rebuild(stream_);
    verlet_contacts(params_);
  } else {
    launch_kick_drift_keys(view(cur_), params_, grid_, sorter_.id_bits(), joined, sorter_.keys(), sorter_.slots(),
                           stream_);
    sort_and_contacts(params_);
  }
  ++host_step_;
  if (fluid_.enabled()) {
    fluid_.after_contacts(view(cur_), scalars(), stream_, stage_events_ ? stage_events_ + kStageFluidSolve : nullptr);
  } else {
    mark(kStageFluidSolve), mark(kStageFluidForces), mark(kStages);
  }
}

void CudaBackend::sort_and_contacts(const SimParams& p) {
  mark(kStageSort);
  sorter_.sort(stream_);
  mark(kStageReorder);
  sorter_.reorder(view(cur_), view(1 - cur_), stream_);
  mark(kStageGather);
  if (gather_lanes_ > 0)
    launch_gather_lanes(gather_lanes_, view(1 - cur_), grid_, p, scalars(), stream_);
  else
    launch_gather(view(1 - cur_), grid_, p, scalars(), stream_);
  cur_ = 1 - cur_;
  mark(kStageWallSum);
  // Sum in a fixed tree order (deterministic for a given grain count) straight into the wall.
  reducer_.sum(g_.wall_fz[0].data(), &scalars()->top.force, stream_);
  mark(kStageFluidGrid);
}

void CudaBackend::verlet_sort_and_count() {
  const uint32_t* when = list_.rebuild_flag();
  sorter_.sort(stream_, when);
  mark(kStageReorder);
  sorter_.reorder(view(cur_), view(1 - cur_), stream_, when);
  sorter_.copy_moved(view(1 - cur_), view(cur_), stream_, when);
  list_.count(view(cur_), grid_, half_skin_, stream_);
}

void CudaBackend::verlet_contacts(const SimParams& p) {
  mark(kStageSort);
  verlet_sort_and_count();
  list_.fill(view(cur_), grid_, half_skin_, scalars(), stream_);
  mark(kStageGather);
  list_.gather(view(cur_), grid_, p, scalars(), stream_);
  mark(kStageWallSum);
  list_.finish_step(scalars(), true, stream_);
  mark(kStageFluidGrid);
}

// At upload (the flag is set): the keys at the uploaded positions, the sort and the counts, then
// the candidate buffer sized from this build (twice its count, at least kVerletRoomPerGrain per
// grain), then the candidates. Forces at step 0 follow (upload); otherwise they come from the file.
void CudaBackend::verlet_upload_build() {
  launch_cell_keys(view(cur_), grid_, sorter_.id_bits(), sorter_.keys(), sorter_.slots(), stream_);
  verlet_sort_and_count();
  const uint64_t total = list_.read_total(stream_);
  const size_t room = std::max<size_t>(2 * total, size_t(kVerletRoomPerGrain) * n_);
  size_t free_b = 0, total_b = 0;
  TILLSIM_CUDA_CHECK(cudaMemGetInfo(&free_b, &total_b));
  const size_t grow = room > list_.capacity() ? (room - list_.capacity()) * sizeof(uint32_t) : 0;
  if (grow > free_b) out_of_memory(grow, free_b, total_b, 0);
  try {
    list_.reserve(room);
  } catch (const DeviceAllocError& e) {
    out_of_memory(e.bytes, free_b, total_b, 0);
  }
  list_.fill(view(cur_), grid_, half_skin_, scalars(), stream_);
}

void CudaBackend::check_list_overflow() {
  if (!verlet_) return;
  const VerletFlags f = list_.read_flags(stream_);
  if (f.overflow == 0) return;
  std::ostringstream m;
  m << "the Verlet list needed " << f.needed << " candidates at step " << f.over_at << ", room for "
    << list_.capacity() << " (twice the count at upload): the packing compacted; continue the run from its last "
    << "snapshot (the list is sized again at upload), or use a smaller --skin";
  throw RunError(m.str());
}

uint64_t CudaBackend::neighbour_list_builds() { return verlet_ ? list_.read_flags(stream_).builds : 0; }

void CudaBackend::compact_history_after(int64_t steps) {
  since_compact_ += steps;
  if (since_compact_ < kHistoryCompactSteps) return;
  launch_compact_history(view(cur_), max_contacts_, compact_scratch_.data(), stream_);
  since_compact_ = 0;
}

cudaGraphExec_t CudaBackend::graph_of_steps(int size) {
  if (graphs_[size][cur_]) return graphs_[size][cur_];
  // Capture the graph for both starting sets now (an even step count leaves cur_ where it was), so
  // that no later call pays an instantiation inside a timed loop.
  const int start = cur_;
  const int64_t step = host_step_;  // (capture launches nothing: the step count is the caller's)
  for (int set : {1 - start, start}) {
    cudaGraphExec_t& exec = graphs_[size][set];
    if (exec || (verlet_ && set != start)) continue;  // (the Verlet list stays in one set)
    cur_ = set;
    cudaGraph_t graph = nullptr;
    TILLSIM_CUDA_CHECK(cudaStreamBeginCapture(stream_, cudaStreamCaptureModeThreadLocal));
    try {
      for (int64_t k = 0; k < kGraphSteps[size]; ++k) launch_step(true);
    } catch (...) {
      cudaStreamEndCapture(stream_, &graph);
      if (graph) cudaGraphDestroy(graph);
      cur_ = start;
      host_step_ = step;
      throw;
    }
    TILLSIM_CUDA_CHECK(cudaStreamEndCapture(stream_, &graph));
    const cudaError_t e = cudaGraphInstantiate(&exec, graph, 0);
    cudaGraphDestroy(graph);
    cur_ = start;
    host_step_ = step;
    TILLSIM_CUDA_CHECK(e);
  }
  return graphs_[size][cur_];
}

GrainView CudaBackend::view(int set) {
  GrainView v;
  v.n = n_;
#define TILLSIM_GRAIN_DEVICE_POINT(m, vm, T, unit, sec, comp, file, sort, ...) \
  v.vm = g_.vm[buffer_of(GrainSort::sort, set)].data();
  TILLSIM_GRAIN_FIELDS(TILLSIM_GRAIN_DEVICE_POINT)
#undef TILLSIM_GRAIN_DEVICE_POINT
  v.h_partner = h_partner_.data();
  v.h_dx = h_d_[0].data(), v.h_dy = h_d_[1].data(), v.h_dz = h_d_[2].data();
  v.cell_start = sorter_.cell_start();
  v.cell_end = sorter_.cell_end();
  return v;
}

}  // namespace

// The grain buffers, history, sort, reduction and scalars for n grains on n_cells contact cells,
// and the Verlet list's buffers (verlet: its first estimate, kVerletRoomPerGrain candidates each).
size_t grain_bytes_for(uint32_t n, int32_t max_contacts, uint32_t n_cells, bool verlet) {
  size_t per_grain = size_t(max_contacts) * (sizeof(uint32_t) + 3 * sizeof(Real)) + sizeof(Real);  // history, scratch
  for (const GrainFieldInfo& f : kGrainFields) per_grain += size_t(grain_buffer_sets(f.sort)) * f.bytes;
  return per_grain * n + CellSorter::bytes_for(n, n_cells) + Reducer::bytes_for(n) + sizeof(DeviceScalars) + 64 +
         (verlet ? VerletStage::bytes_for(n) : 0);
}

namespace {

uint64_t CudaBackend::device_bytes() const {
  uint64_t b = 0;
#define TILLSIM_GRAIN_DEVICE_BYTES(m, v, ...) \
  for (const auto& a : g_.v) b += a.bytes();
  TILLSIM_GRAIN_FIELDS(TILLSIM_GRAIN_DEVICE_BYTES)
#undef TILLSIM_GRAIN_DEVICE_BYTES
  b += h_partner_.bytes() + compact_scratch_.bytes();
  for (const auto& a : h_d_) b += a.bytes();
  return b + sorter_.bytes() + reducer_.bytes() + scalars_.bytes() + max_out_.bytes() + fluid_.bytes() +
         list_.bytes();
}

void CudaBackend::out_of_memory(size_t requested, size_t free_b, size_t total_b, size_t held) const {
  const size_t need = grain_bytes_for(n_, max_contacts_, grid_.n_cells(), verlet_);
  uint32_t lo = 0, hi = n_;
  while (lo < hi) {  // largest grain count whose buffers fit in what is free
    const uint32_t mid = lo + (hi - lo + 1) / 2;
    if (grain_bytes_for(mid, max_contacts_, grid_.n_cells(), verlet_) <= free_b + held)
      lo = mid;
    else
      hi = mid - 1;
  }
  std::ostringstream m;
  m << "out of device memory: " << n_ << " grains with max_contacts = " << max_contacts_ << " need " << need
    << " bytes (" << need / std::max<uint32_t>(n_, 1) << " per grain; this request: " << requested << " bytes), "
    << free_b + held << " of " << total_b << " bytes are free on " << description_ << ": about " << lo
    << " grains would fit";
  throw RunError(m.str());
}

void CudaBackend::allocate(uint32_t n, int32_t max_contacts, uint32_t n_cells) {
  const size_t need = grain_bytes_for(n, max_contacts, n_cells, verlet_);
  size_t free_b = 0, total_b = 0;
  TILLSIM_CUDA_CHECK(cudaMemGetInfo(&free_b, &total_b));
  // Room taken by buffers of an earlier upload counts as free: they are released first.
  const size_t held = device_bytes();
  auto fail = [&](size_t requested) { out_of_memory(requested, free_b, total_b, held); };
  if (need > free_b + held) fail(need);
  try {
#define TILLSIM_GRAIN_DEVICE_ALLOCATE(m, v, ...) \
  for (auto& a : g_.v) a.allocate(n);
    TILLSIM_GRAIN_FIELDS(TILLSIM_GRAIN_DEVICE_ALLOCATE)
#undef TILLSIM_GRAIN_DEVICE_ALLOCATE
    const size_t slots = size_t(n) * size_t(max_contacts);
    h_partner_.allocate(slots);
    for (auto& a : h_d_) a.allocate(slots);
    compact_scratch_.allocate(n);
    sorter_.resize(n, n_cells);
    reducer_.resize(n);
    scalars_.allocate(1);
    max_out_.allocate(1);
    if (verlet_)
      list_.resize(n, stream_);
    else
      list_ = VerletStage();
  } catch (const DeviceAllocError& e) {
    fail(e.bytes);
  }
}

void CudaBackend::upload(const State& s) {
  TILLSIM_CUDA_CHECK(cudaSetDevice(device_));
  TILLSIM_CUDA_CHECK(cudaStreamSynchronize(stream_));
  reset_graphs();
  params_ = s.params;
  n_ = uint32_t(s.grains.size());
  max_contacts_ = s.params.max_contacts;
  Real r_max = 0;
  for (Real r : s.grains.radius) r_max = std::max(r_max, r);
  half_skin_ = verlet_ ? Real(skin_) * r_max : Real(0);
  grid_ = make_contact_grid(params_, r_max, verlet_, skin_);
  host_step_ = s.time.step;
  allocate(n_, max_contacts_, grid_.n_cells());
  gather_lanes_ = choose_gather_lanes();

  host_.load(s);
  cur_ = 0;
  const GrainView h = host_.view();
#define TILLSIM_GRAIN_UPLOAD(m, v, ...) g_.v[0].copy_from_host(h.v, n_, stream_);
  TILLSIM_GRAIN_FIELDS(TILLSIM_GRAIN_UPLOAD)
#undef TILLSIM_GRAIN_UPLOAD
  const size_t slots = size_t(n_) * size_t(max_contacts_);
  h_partner_.copy_from_host(h.h_partner, slots, stream_);
  h_d_[0].copy_from_host(h.h_dx, slots, stream_);
  h_d_[1].copy_from_host(h.h_dy, slots, stream_);
  h_d_[2].copy_from_host(h.h_dz, slots, stream_);
  since_compact_ = 0;

  DeviceScalars sc{};
  sc.top = params_.top;
  sc.walls = make_walls(params_);
  sc.t = s.time.t;
  sc.step = s.time.step;
  sc.overflow = {kNoOverflow, kNoOverflow};
  TILLSIM_CUDA_CHECK(cudaMemcpyAsync(scalars(), &sc, sizeof sc, cudaMemcpyHostToDevice, stream_));

  if (verlet_) {
    // The list is built now (its buffer sized by the build), at any step: a list built before the
    // first drift gives the bits of one built after it (physics/verlet_list.h).
    verlet_upload_build();
    if (s.time.step == 0) {
      SimParams p0 = params_;
      p0.dt = 0;
      list_.gather(view(cur_), grid_, p0, scalars(), stream_);
    }
    list_.finish_step(scalars(), s.time.step == 0, stream_);  // the build counted, the flag cleared
    if (s.time.step == 0) check_overflow();
  } else if (s.time.step == 0) {
    // A fresh input has no forces yet: evaluate them at t = 0 with no tangential increment, so
    // the first half kick uses F(0) and new contacts start with zero history (as the CPU backend).
    launch_cell_keys(view(cur_), grid_, sorter_.id_bits(), sorter_.keys(), sorter_.slots(), stream_);
    SimParams p0 = params_;
    p0.dt = 0;
    sort_and_contacts(p0);
    check_overflow();
  }
  // Otherwise forces, torques, wall force and history come from the file (exact restart).
  fluid_.upload(s, grid_, view(cur_), scalars(), stream_);
  TILLSIM_CUDA_CHECK(cudaStreamSynchronize(stream_));
}

// --- contact gather choice ---
int CudaBackend::gather_lanes_requested(BackendOptions::Gather g) {
  switch (g) {
    case BackendOptions::Gather::Thread:
      return 0;
    case BackendOptions::Gather::Warp:
      return 32;
    case BackendOptions::Gather::Lanes16:
      return 16;
    case BackendOptions::Gather::Lanes8:
      return 8;
    case BackendOptions::Gather::Auto:
      break;
  }
  return -1;
}

// Auto: 8 lanes per grain while the n * 8 lanes fit in one wave of the GPU's resident threads
// (n <= 2048 * SMs / 8 ~ 3.4e4 on an H100), one thread per grain above (enough grains to hide
// latency, no lane overhead). Measured on an H100 (bench, double): 1e4 grains lanes8 48.5 us vs
// thread 85.4 us; 1e5 grains thread 125.5 us vs lanes8 194.2 us. A lane gather needing more than the default 48 KB of shared
// memory per block (a huge max_contacts) falls back to one thread per grain.
int CudaBackend::choose_gather_lanes() const {
  const auto fits = [&](int lanes) { return gather_lanes_shared_bytes(lanes, max_contacts_) <= 48 * 1024; };
  if (gather_request_ >= 0) return gather_request_ > 0 && fits(gather_request_) ? gather_request_ : 0;
  int sms = 0;
  TILLSIM_CUDA_CHECK(cudaDeviceGetAttribute(&sms, cudaDevAttrMultiProcessorCount, device_));
  return uint64_t(n_) * 8ull <= 2048ull * uint64_t(sms) && fits(8) ? 8 : 0;
}

std::string CudaBackend::gather_name() const {
  if (verlet_) return "thread (Verlet list)";
  std::string name = gather_lanes_ > 0 ? "lanes" + std::to_string(gather_lanes_) : "thread";
  if (gather_lanes_ == 32) name = "warp";
  return name + (gather_request_ < 0 ? " (auto)" : " (--gather)");
}

void CudaBackend::check_overflow() {
  OverflowRecord r{};
  TILLSIM_CUDA_CHECK(cudaMemcpyAsync(&r, &scalars()->overflow, sizeof r, cudaMemcpyDeviceToHost, stream_));
  TILLSIM_CUDA_CHECK(cudaStreamSynchronize(stream_));
  check_list_overflow();  // first: a list without room skips the gathers whose counts follow
  if (r.step != kNoOverflow)
    throw RunError(contact_overflow_message(uint32_t(r.id_count >> 32), uint32_t(r.id_count & 0xFFFFFFFFu),
                                            max_contacts_, int64_t(r.step)));
}

void CudaBackend::advance(int64_t steps) {
  if (steps <= 0) return;
  TILLSIM_CUDA_CHECK(cudaSetDevice(device_));
  launch_step(false);
  compact_history_after(1);
  int64_t left = steps - 1;
  // The fluid stage's data-dependent Jacobi loop reads the device once per fluid step, so
  // steps with the fluid on are launched directly, never from a graph (fluid_stage.cuh).
  if (use_graphs_ && !stage_events_ && !fluid_.enabled())
    for (int g = 0; g < kGraphSizes; ++g)
      for (; left >= kGraphSteps[g]; left -= kGraphSteps[g]) {
        TILLSIM_CUDA_CHECK(cudaGraphLaunch(graph_of_steps(g), stream_));
        host_step_ += kGraphSteps[g];
        compact_history_after(kGraphSteps[g]);
      }
  for (; left > 0; --left) {
    launch_step(true);
    compact_history_after(1);
  }
  launch_top_wall(scalars(), params_, true, false, stream_);
  launch_finish_kick(view(cur_), params_, stream_);
  check_overflow();
}

// Watchdog: a device scan reduced to two words; only when it finds a problem does the
// state travel, for the host reference scan to name the grain and the partner.
WatchdogReport CudaBackend::check(const SimParams& p, const WatchdogLimits& lim) {
  // WatchdogScan::Host: the host scan of a download (the reference; a download every watchdog
  // chunk of 200 steps) instead of the device scan.
  if (host_watchdog_) return Backend::check(p, lim);
  const BackendStatus st = status();
  SimParams now = params_;
  now.top = st.top;
  if (!watch_.data()) watch_.allocate(1);
  const WatchdogWords w = run_watchdog_scan(view(cur_), now, grid_, lim, watch_.data(), stream_);
  Real worst = 0;
  if (w.overlap) {
#if defined(TILLSIM_SINGLE_PRECISION)
    const uint32_t b = uint32_t(w.overlap);
#else
    const unsigned long long b = w.overlap;
#endif
    std::memcpy(&worst, &b, sizeof worst);
  }
  WatchdogReport r;
  r.step = st.step;
  r.t = st.t;
  if (w.first == ~0ull && !(worst > lim.overlap_fraction) && watchdog_top_wall(st.top, now.domain) == kWatchOk)
    return r;
  r = Backend::check(p, lim);
  if (r.ok()) {  // (the host scan saw nothing: report what the device saw)
    r.code = w.first != ~0ull ? uint32_t(w.first >> 32) : (worst > lim.overlap_fraction ? kWatchOverlap : kWatchWall);
    if (w.first != ~0ull) r.grain = uint32_t(w.first & 0xFFFFFFFFu);
    r.value = worst;
    r.limit = lim.overlap_fraction;
  }
  return r;
}

BackendStatus CudaBackend::status() {
  TILLSIM_CUDA_CHECK(cudaSetDevice(device_));
  reducer_.max(g_.n_contacts[0].data(), max_out_.data(), stream_);
  DeviceScalars sc{};
  uint32_t max_seen = 0;
  TILLSIM_CUDA_CHECK(cudaMemcpyAsync(&sc, scalars(), sizeof sc, cudaMemcpyDeviceToHost, stream_));
  TILLSIM_CUDA_CHECK(cudaMemcpyAsync(&max_seen, max_out_.data(), sizeof max_seen, cudaMemcpyDeviceToHost, stream_));
  TILLSIM_CUDA_CHECK(cudaStreamSynchronize(stream_));
  BackendStatus st;
  st.top = sc.top;
  st.t = sc.t;
  st.step = sc.step;
  st.max_contacts_seen = max_seen;
  fluid_.fill_status(st);
  return st;
}

void CudaBackend::download(State& s) {
  TILLSIM_CUDA_CHECK(cudaSetDevice(device_));
  const GrainView h = host_.view();
#define TILLSIM_GRAIN_DOWNLOAD(m, v, T, unit, sec, comp, file, sort, ...) \
  g_.v[buffer_of(GrainSort::sort, cur_)].copy_to_host(h.v, n_, stream_);
  TILLSIM_GRAIN_FIELDS(TILLSIM_GRAIN_DOWNLOAD)
#undef TILLSIM_GRAIN_DOWNLOAD
  const size_t slots = size_t(n_) * size_t(max_contacts_);
  h_partner_.copy_to_host(h.h_partner, slots, stream_);
  h_d_[0].copy_to_host(h.h_dx, slots, stream_);
  h_d_[1].copy_to_host(h.h_dy, slots, stream_);
  h_d_[2].copy_to_host(h.h_dz, slots, stream_);
  DeviceScalars sc{};
  TILLSIM_CUDA_CHECK(cudaMemcpyAsync(&sc, scalars(), sizeof sc, cudaMemcpyDeviceToHost, stream_));
  TILLSIM_CUDA_CHECK(cudaStreamSynchronize(stream_));
  fluid_.download(s, h.id, stream_);  // h.id holds the ids of the current slots
  host_.store(s);
  s.params.top = sc.top;
  s.time.t = sc.t;
  s.time.step = sc.step;
}

void CudaBackend::set_params(const SimParams& p) {
  if (n_ > 0 && p.max_contacts != max_contacts_)
    throw RunError("set_params cannot change max_contacts of an uploaded state (" + std::to_string(max_contacts_) +
                   " -> " + std::to_string(p.max_contacts) + "): upload the state again");
  TILLSIM_CUDA_CHECK(cudaSetDevice(device_));
  reset_graphs();
  params_ = p;
  fluid_.set_params(p);
  if (!scalars_.data()) return;
  // The top wall (its mode and state) comes with the parameters, as in the CPU backend.
  TILLSIM_CUDA_CHECK(cudaMemcpyAsync(&scalars()->top, &params_.top, sizeof(TopWall), cudaMemcpyHostToDevice, stream_));
  launch_make_walls(scalars(), params_, stream_);
  TILLSIM_CUDA_CHECK(cudaStreamSynchronize(stream_));
}

std::string CudaBackend::profile(int64_t steps) {
  TILLSIM_CUDA_CHECK(cudaSetDevice(device_));
  cudaEvent_t ev[kStages + 1];
  for (auto& e : ev) TILLSIM_CUDA_CHECK(cudaEventCreate(&e));
  double ms[kStages] = {0};
  stage_events_ = ev;
  try {
    for (int64_t k = 0; k < steps; ++k) {
      launch_step(k > 0);  // the second half of the step before is part of the integrate stage
      TILLSIM_CUDA_CHECK(cudaEventSynchronize(ev[kStages]));
      for (int st = 0; st < kStages; ++st) {
        float t = 0;
        TILLSIM_CUDA_CHECK(cudaEventElapsedTime(&t, ev[st], ev[st + 1]));
        ms[st] += t;
      }
    }
  } catch (...) {
    stage_events_ = nullptr;
    for (auto& e : ev) cudaEventDestroy(e);
    throw;
  }
  stage_events_ = nullptr;
  for (auto& e : ev) cudaEventDestroy(e);
  // Close the last step so that the state is consistent again.
  launch_top_wall(scalars(), params_, true, false, stream_);
  launch_finish_kick(view(cur_), params_, stream_);
  check_overflow();
  static const char* names[kStages] = {"integrate (top wall, kick, drift, keys)",
                                       "cell sort (count, scan, scatter)",
                                       "reorder grains, cell bounds",
                                       "contact gather (history in place)",
                                       "wall force sum (CUB)",
                                       "fluid: porosity gather",
                                       "fluid: rows, solve, read-back, grad p",
                                       "fluid: force per grain"};
  double total = 0;
  for (double v : ms) total += v;
  std::ostringstream m;
  char line[160];
  for (int st = 0; st < kStages; ++st) {
    if (st >= kStageFluidGrid && !fluid_.enabled()) continue;
    std::snprintf(line, sizeof line, "    %-42s %9.2f us  %5.1f %%\n", names[st], 1e3 * ms[st] / double(steps),
                  total > 0 ? 100.0 * ms[st] / total : 0.0);
    m << line;
  }
  std::snprintf(line, sizeof line, "    %-42s %9.2f us (events, no graph)\n", "total", 1e3 * total / double(steps));
  m << line;
  return m.str();
}

}  // namespace
}  // namespace gpu

bool cuda_backend_usable(int device, std::string* why) {
  auto no = [&](const std::string& reason) {
    if (why) *why = reason;
    (void)cudaGetLastError();
    return false;
  };
  int count = 0;
  const cudaError_t e = cudaGetDeviceCount(&count);
  if (e != cudaSuccess) return no(std::string("no CUDA device (") + cudaGetErrorString(e) + ")");
  if (count == 0) return no("no CUDA device");
  if (device < 0 || device >= count)
    return no("CUDA device " + std::to_string(device) + " does not exist (" + std::to_string(count) + " device" +
              (count == 1 ? "" : "s") + " visible)");
  cudaDeviceProp p{};
  if (cudaGetDeviceProperties(&p, device) != cudaSuccess)
    return no("cannot query CUDA device " + std::to_string(device));
  if (p.major * 10 + p.minor < 75)
    return no("CUDA device " + std::to_string(device) + " (" + p.name + ") has compute capability " +
              std::to_string(p.major) + "." + std::to_string(p.minor) + "; tillsim needs 7.5 or newer");
  if (cudaSetDevice(device) != cudaSuccess) return no("cannot select CUDA device " + std::to_string(device));
  cudaFuncAttributes a{};
  const cudaError_t k = cudaFuncGetAttributes(&a, gpu::probe_kernel);
  if (k != cudaSuccess)
    return no(std::string("CUDA device ") + std::to_string(device) + " (" + p.name + ", compute capability " +
              std::to_string(p.major) + "." + std::to_string(p.minor) + ") cannot run this build's kernels (" +
              cudaGetErrorString(k) + "): rebuild with CMAKE_CUDA_ARCHITECTURES including " +
              std::to_string(p.major * 10 + p.minor));
  return true;
}

std::unique_ptr<Backend> make_cuda_backend(const BackendOptions& options) {
  std::string why;
  if (!cuda_backend_usable(options.device, &why)) throw RunError("CUDA backend unavailable: " + why);
  return std::make_unique<gpu::CudaBackend>(options);
}

std::string cuda_profile_steps(Backend& b, int64_t steps) {
  auto* c = dynamic_cast<gpu::CudaBackend*>(&b);
  return c && steps > 0 ? c->profile(steps) : std::string();
}

uint64_t cuda_neighbour_list_builds(Backend& b) {
  auto* c = dynamic_cast<gpu::CudaBackend*>(&b);
  return c ? c->neighbour_list_builds() : 0;
}

uint64_t cuda_state_bytes(const State& s, const BackendOptions& o) {
  const bool verlet = o.neighbour_list == BackendOptions::NeighbourList::Verlet;
  Real r_max = 0;
  for (Real r : s.grains.radius) r_max = std::max(r_max, r);
  const CellGrid grid = make_contact_grid(s.params, r_max, verlet, o.skin);
  const uint32_t n = uint32_t(s.grains.size());
  const uint64_t fluid_cells = s.params.fluid.enabled ? make_fluid_grid(s.params).n_cells() : 0;
  return gpu::grain_bytes_for(n, s.params.max_contacts, grid.n_cells(), verlet) +
         gpu::FluidStage::bytes_for(n, fluid_cells);
}

uint64_t cuda_free_bytes(int device) {
  TILLSIM_CUDA_CHECK(cudaSetDevice(device));
  size_t free_b = 0, total_b = 0;
  TILLSIM_CUDA_CHECK(cudaMemGetInfo(&free_b, &total_b));
  return free_b;
}

std::string cuda_gather_name(const Backend& b) {
  const auto* c = dynamic_cast<const gpu::CudaBackend*>(&b);
  return c ? c->gather_name() : std::string();
}

uint64_t cuda_device_bytes(const Backend& b) {
  const auto* c = dynamic_cast<const gpu::CudaBackend*>(&b);
  return c ? c->device_bytes() : 0;
}

}  // namespace tillsim
