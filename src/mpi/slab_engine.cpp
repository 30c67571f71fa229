#include "mpi/slab_engine.h"

#include <algorithm>
#include <cstring>
#include <sstream>
#include <string>
#include <type_traits>
#include <utility>

#include "cpu_backend.h"
#include "mpi/comm.h"
#include "mpi/shared_state.h"
#include "tillsim/contact_load.h"
#include "tillsim/error.h"
#include "tillsim/fluid.h"
#include "tillsim/mpi/snapshot_io.h"
#include "tillsim/physics/clock.h"
#include "tillsim/physics/walls.h"

namespace tillsim {

namespace {

static_assert(std::is_trivially_copyable_v<SimParams>, "SimParams is broadcast as bytes");

// The clock and sizes rank 0 broadcasts with the parameters at an upload.
struct UploadHeader {
  double t = 0;  // s
  int64_t step = 0;
  Real r_max = 0;  // m, of every grain
  uint32_t n = 0;  // grains of the whole simulation
};

// What a ghost needs between builds (the rest of it does not change): x, v, w.
constexpr size_t kGhostReals = 9;
// A grain's fluid force as it travels at an upload and a gather: fx, fy, fz.
constexpr size_t kForceBytes = 3 * sizeof(Real);

template <class T>
void put(std::vector<unsigned char>& out, const T& v) {
  const size_t at = out.size();
  out.resize(at + sizeof(T));
  std::memcpy(out.data() + at, &v, sizeof(T));
}

template <class T>
T get(const unsigned char* p) {
  T v;
  std::memcpy(&v, p, sizeof(T));
  return v;
}

}  // namespace

SlabEngine::SlabEngine(MPI_Comm comm, const BackendOptions& o)
    : comm_(comm), rank_(mpi::rank_of(comm)), ranks_(mpi::size_of(comm)), options_(o) {}

void SlabEngine::upload(const State* s) {
  begin_upload(s);
  std::vector<std::vector<unsigned char>> out(static_cast<size_t>(ranks_)), forces(out.size());
  mpi::collectively(comm_, [&] {
    if (rank_ != 0) return;
    GrainStorage all;
    all.load(*s);
    to_owners(all, s->fluid, out, forces);
  });
  ++spreads_;
  end_upload(out, forces);
}

void SlabEngine::upload_from_file(const State* s, std::string path) {
  begin_upload(s);
  mpi::broadcast_elements(comm_, path);
  std::ostringstream warned;  // (rank 0 printed the file's warnings when it read the file)
  const mpi::SnapshotBlock b = mpi::read_snapshot_block(comm_, path, warned);
  std::vector<std::vector<unsigned char>> out(static_cast<size_t>(ranks_)), forces(out.size());
  mpi::collectively(comm_, [&] {
    if (b.n_total != n_total_ || b.state.time.step != step_ || b.state.params.max_contacts != params_.max_contacts)
      throw InputError(path + ": the file changed while the run read it (" + std::to_string(n_total_) +
                       " grains at step " + std::to_string(step_) + " first, " + std::to_string(b.n_total) +
                       " at step " + std::to_string(b.state.time.step) + " then); leave it alone while a run starts");
    GrainStorage mine;
    mine.load(b.state, uint32_t(b.first));
    to_owners(mine, b.state.fluid, out, forces);
  });
  end_upload(out, forces);
}

void SlabEngine::begin_upload(const State* s) {
  UploadHeader h;
  if (rank_ == 0) {
    params_ = s->params;
    h.t = s->time.t;
    h.step = s->time.step;
    for (Real r : s->grains.radius) h.r_max = std::max(h.r_max, r);
    h.n = uint32_t(s->grains.size());
  }
  mpi::broadcast(comm_, params_);
  mpi::broadcast(comm_, h);
  t_ = h.t;
  step_ = h.step;
  n_total_ = h.n;
  r_max_ = h.r_max;
  half_skin_ = Real(options_.skin) * h.r_max;
  range_ = Real(2) * (h.r_max + half_skin_);
  BackendOptions grid = options_;  // (mpi_ranks is this communicator's)
  grid.mpi_ranks = ranks_;
  mpi::collectively(comm_, [&] { layout_ = slab_layout_of(params_, h.r_max, grid); });
  fluid_on_ = params_.fluid.enabled != 0;
  // The grains of every fluid cell within half a cell of its centre (its trilinear weights) are on
  // the cell's rank at a porosity step, which always rebuilds: owned, or ghosts.
  ghost_range_x_ = fluid_on_ ? std::max(range_, Real(0.5) * make_fluid_grid(params_).h.x) : range_;
  ghost_range_y_ = fluid_on_ ? std::max(range_, Real(0.5) * make_fluid_grid(params_).h.y) : range_;
  mpi::collectively(comm_, [&] { grid_ = make_contact_grid(params_, h.r_max, true, options_.skin); });
  if (fluid_on_) begin_fluid(s);
}

void SlabEngine::begin_fluid(const State* s) {
  FluidArrays a;
  int32_t unconverged = 0;
  Real floor = 0;  // (of the whole state's porosity, as on one rank)
  if (rank_ == 0) {
    a = stage_fluid_arrays(*s, make_fluid_grid(params_));
    unconverged = s->fluid.unconverged;
    floor = fluid_numbers(*s).round_off_floor;
  }
  mpi::broadcast(comm_, unconverged);
  mpi::broadcast(comm_, floor);
  fluid_.begin(comm_, params_, layout_, std::move(a), unconverged, floor);
}

// CpuBackend::upload's first fluid state: the Dirichlet layers, the porosity of the packing, the
// gradients, the fluid forces joining F(0).
void SlabEngine::first_fluid_state() {
  fluid_.set_top_layers(params_.top, t_);
  if (!params_.fluid.fixed_porosity) fluid_.grain_to_grid(g_.view(), grid_, params_.dt, true);
  fluid_.gradients();
  fluid_.forces(g_.view(), params_.gravity, mask(), ffx_, ffy_, ffz_);
}

void SlabEngine::to_owners(GrainStorage& from, const FluidState& fluid, std::vector<std::vector<unsigned char>>& out,
                           std::vector<std::vector<unsigned char>>& forces) const {
  const GrainView v = from.view();
  const bool rows = fluid.grain_fx.size() == v.n;
  for (uint32_t k = 0; k < v.n; ++k) {
    const size_t q = size_t(layout_.owner(v.x[k], v.y[k]));
    from.append_record(k, out[q]);
    if (!fluid_on_) continue;
    for (Real f :
         {rows ? fluid.grain_fx[k] : Real(0), rows ? fluid.grain_fy[k] : Real(0), rows ? fluid.grain_fz[k] : Real(0)})
      put(forces[q], f);
  }
}

void SlabEngine::end_upload(const std::vector<std::vector<unsigned char>>& out,
                            const std::vector<std::vector<unsigned char>>& forces) {
  const size_t rb = GrainStorage::record_bytes(params_.max_contacts);
  std::vector<int> from;
  const std::vector<unsigned char> mine = mpi::exchange(comm_, out, rb, &from);
  n_own_ = uint32_t(mine.size() / rb);
  g_.load_records(mine.data(), n_own_, params_.max_contacts);
  if (fluid_on_) {  // slot k is the k-th record, whose force came in the same place
    const std::vector<unsigned char> f = mpi::exchange_known(comm_, forces, kForceBytes, from);
    ffx_.resize(n_own_), ffy_.resize(n_own_), ffz_.resize(n_own_);
    for (uint32_t k = 0; k < n_own_; ++k) {
      const unsigned char* at = f.data() + size_t(k) * kForceBytes;
      ffx_[k] = get<Real>(at), ffy_[k] = get<Real>(at + sizeof(Real)), ffz_[k] = get<Real>(at + 2 * sizeof(Real));
    }
  }
  g_.cell_start.assign(grid_.n_cells(), 0);
  g_.cell_end.assign(grid_.n_cells(), 0);
  gather_footprint();
  owned_.assign(n_own_, 1);
  send_.assign(size_t(ranks_), {});
  recv_.clear();
  recv_from_.assign(static_cast<size_t>(ranks_), 0);
  list_valid_ = false;
  list_builds_ = 0;
  max_seen_ = 0;
  const OmpThreadScope scope(options_.threads);
  if (step_ == 0) {  // the forces at t = 0, as CpuBackend::upload
    redistribute();
    compute_contacts(Real(0));
    if (fluid_on_) first_fluid_state();
  } else if (fluid_on_) {
    fluid_.gradients();  // a function of p alone: the bits of the solve that wrote p
  }
}

void SlabEngine::gather_footprint() {
  const RankFootprint mine{fluid_on_ ? fluid_.held_cells() : 0, fluid_on_ ? fluid_.owned_cells() : 0,
                           uint64_t(g_.cell_start.size()), fluid_on_ ? fluid_.neighbours() : 0};
  std::vector<unsigned char> bytes(sizeof mine);
  std::memcpy(bytes.data(), &mine, sizeof mine);
  uint32_t unused = 0;
  const std::vector<unsigned char> all = mpi::all_gather(comm_, bytes, &unused);
  footprint_.assign(all.size() / sizeof mine, RankFootprint{});
  std::memcpy(footprint_.data(), all.data(), footprint_.size() * sizeof mine);
}

std::vector<unsigned char> SlabEngine::owned_fluid_forces(const std::vector<uint32_t>& slots) const {
  std::vector<unsigned char> out;
  out.reserve(slots.size() * kForceBytes);
  for (uint32_t k : slots)
    for (Real f : {ffx_[k], ffy_[k], ffz_[k]}) put(out, f);
  return out;
}

void SlabEngine::gather(State* s) {
  const size_t rb = GrainStorage::record_bytes(params_.max_contacts);
  std::vector<unsigned char> mine;
  mine.reserve(size_t(n_own_) * rb);
  std::vector<uint32_t> slots;
  for (uint32_t k = 0; k < g_.size(); ++k)
    if (owned_[k]) g_.append_record(k, mine), slots.push_back(k);
  const std::vector<unsigned char> all = mpi::gather_to_root(comm_, mine, rb);
  std::vector<unsigned char> forces;
  FluidState cells;
  if (fluid_on_) {  // the forces in the records' order; the cells on every rank (cheap: few)
    forces = mpi::gather_to_root(comm_, owned_fluid_forces(slots), kForceBytes);
    fluid_.whole(cells);
  }
  ++gathers_;
  if (rank_ != 0) return;
  GrainStorage every;  // ids 0..n-1: store() writes them in id order
  every.load_records(all.data(), uint32_t(all.size() / rb), params_.max_contacts);
  every.store(*s);
  s->params.top = params_.top;
  s->time.t = t_;
  s->time.step = step_;
  if (!fluid_on_) return;
  FluidState& f = s->fluid;
  f.p = std::move(cells.p), f.phi = std::move(cells.phi), f.dphi_dt = std::move(cells.dphi_dt);
  f.k = std::move(cells.k), f.vx = std::move(cells.vx), f.vy = std::move(cells.vy), f.vz = std::move(cells.vz);
  f.unconverged = cells.unconverged;
  const GrainView v = every.view();
  f.grain_fx.assign(v.n, 0), f.grain_fy.assign(v.n, 0), f.grain_fz.assign(v.n, 0);
  for (uint32_t k = 0; k < v.n; ++k) {
    const unsigned char* at = forces.data() + size_t(k) * kForceBytes;
    const uint32_t i = v.id[k];
    f.grain_fx[i] = get<Real>(at), f.grain_fy[i] = get<Real>(at + sizeof(Real));
    f.grain_fz[i] = get<Real>(at + 2 * sizeof(Real));
  }
}

void SlabEngine::write_snapshot(const State* s, std::string path) {
  mpi::broadcast_elements(comm_, path);
  State local;
  if (rank_ == 0) local = mpi::shared_part(*s);
  mpi::broadcast_shared_part(comm_, local);
  local.params.top = params_.top;  // as gather: the engine's wall and clock
  local.time.t = t_;
  local.time.step = step_;
  std::vector<uint64_t> ids;
  std::vector<Real> load;
  if (fluid_on_) load = owned_contact_load();
  mpi::collectively(comm_, [&] {
    std::vector<uint32_t> slots;
    slots.reserve(n_own_);
    const GrainView v = g_.view();
    for (uint32_t k = 0; k < v.n; ++k)
      if (owned_[k]) slots.push_back(k);
    g_.store_rows(slots, local);
    ids.reserve(slots.size());
    for (uint32_t k : slots) ids.push_back(v.id[k]);
    if (!fluid_on_) return;
    FluidState& f = local.fluid;  // the rows of `slots`
    f.grain_fx.clear(), f.grain_fy.clear(), f.grain_fz.clear();
    for (uint32_t k : slots)
      f.grain_fx.push_back(ffx_[k]), f.grain_fy.push_back(ffy_[k]), f.grain_fz.push_back(ffz_[k]);
    f.grain_load = std::move(load);
  });
  if (fluid_on_) fluid_.whole(local.fluid);
  mpi::write_snapshot_collective(comm_, path, local, ids, n_total_);
}

std::vector<Real> SlabEngine::owned_contact_load() {
  // The partners of an owned grain's contacts are owned or ghosts (they are on its list); the
  // ghosts' velocities of the second half kick come from their owners first. Without a list (an
  // upload of a step > 0, no step yet) the ghosts are chosen now, and the list is built again at
  // the next step, as on one rank.
  const bool had_list = list_valid_;
  if (had_list)
    refresh_ghosts();
  else
    redistribute();
  list_valid_ = had_list;
  std::vector<Real> load;
  mpi::collectively(comm_, [&] {
    // Rows: the owned slots in slot order (the order of write_snapshot's rows), then the ghosts.
    const GrainView v = g_.view();
    std::vector<uint32_t> slots;
    slots.reserve(v.n);
    for (int own = 1; own >= 0; --own)
      for (uint32_t k = 0; k < v.n; ++k)
        if (owned_[k] == own) slots.push_back(k);
    State rows;
    rows.params = params_;
    g_.store_rows(slots, rows);
    std::vector<uint32_t> ids(slots.size());
    for (size_t q = 0; q < slots.size(); ++q) ids[q] = v.id[slots[q]];
    load = vertical_contact_load(rows, n_own_, ids, r_max_);
  });
  return load;
}

void SlabEngine::advance(int64_t steps) {
  const OmpThreadScope scope(options_.threads);
  for (int64_t k = 0; k < steps; ++k) step();
}

BackendStatus SlabEngine::status() const {
  BackendStatus st;
  st.top = params_.top;
  st.t = t_;
  st.step = step_;
  st.max_contacts_seen = max_seen_;
  if (fluid_on_) fluid_.fill(st);
  return st;
}

void SlabEngine::set_params(const SimParams& p) {
  SimParams q = p;
  mpi::broadcast(comm_, q);
  check_params_change(params_, q);  // (the same answer on every rank)
  params_ = q;
}

// CpuBackend::advance's step over the owned grains; the rebuild decision is global.
void SlabEngine::step() {
  const Real area = params_.domain.length.x * params_.domain.length.y;
  top_wall_half_kick(params_.top, t_, area, Real(0.5) * params_.dt);
  top_wall_drift(params_.top, params_.dt);
  kick_drift_grains(g_.view(), params_, mask());
  // The fluid's grain -> grid step after this step's contacts reads fresh bins and ghosts: a
  // porosity step rebuilds, as on one rank (the same on every rank: no reduction).
  const FluidParams& fp = params_.fluid;
  const bool porosity_step = fluid_on_ && !fp.fixed_porosity && (step_ + 1) % fp.n_dem == 0;
  const bool rebuild = !list_valid_ || porosity_step ||
                       mpi::any(comm_, verlet_list_too_old(g_.view(), list_, grid_, half_skin_, mask()));
  if (rebuild)
    redistribute();
  else
    refresh_ghosts();
  compute_contacts(params_.dt);
  ++step_;
  t_ = clock_step(t_, params_.dt);
  if (fluid_on_) {
    if (step_ % fp.n_dem == 0) {
      if (!fp.fixed_porosity) fluid_.grain_to_grid(g_.view(), grid_, params_.dt, false);
      fluid_.solve(params_.top, t_, params_.dt, step_);
    }
    fluid_.forces(g_.view(), params_.gravity, mask(), ffx_, ffy_, ffz_);
  }
  top_wall_half_kick(params_.top, t_, area, Real(0.5) * params_.dt);
  finish_kick_grains(g_.view(), params_, mask());
}

void SlabEngine::redistribute() {
  const size_t rb = GrainStorage::record_bytes(params_.max_contacts);
  const size_t P = size_t(ranks_);
  // 1. Migration: each owned grain that has left the brick to the rank of its brick, with its
  // history; the others stay where they are (keep).
  std::vector<std::vector<unsigned char>> out(P);
  std::vector<uint32_t> keep;
  keep.reserve(n_own_);
  const GrainView v = g_.view();
  for (uint32_t k = 0; k < v.n; ++k) {
    if (!owned_[k]) continue;
    const int q = layout_.owner(v.x[k], v.y[k]);
    if (q == rank_)
      keep.push_back(k);
    else
      g_.append_record(k, out[size_t(q)]);
  }
  std::vector<unsigned char> arrived = mpi::exchange(comm_, out, rb);
  const uint32_t n_kept = uint32_t(keep.size());
  n_own_ = n_kept + uint32_t(arrived.size() / rb);
  // 2. Ghosts: a copy of every owned grain (kept ones k < n_kept, then the arrived ones) within
  // the range of a neighbour's brick along x and along y (faces, edges and corners), to it.
  std::vector<std::vector<uint32_t>> sent(P);
  for (auto& o : out) o.clear();
  for (int q : layout_.neighbours(rank_))
    for (uint32_t k = 0; k < n_own_; ++k) {
      const unsigned char* rec = k < n_kept ? nullptr : arrived.data() + size_t(k - n_kept) * rb;
      const Real x = rec ? GrainStorage::record_x(rec) : v.x[keep[k]];
      const Real y = rec ? GrainStorage::record_y(rec) : v.y[keep[k]];
      if (!layout_.near(x, y, q, ghost_range_x_, ghost_range_y_)) continue;
      if (rec)
        out[size_t(q)].insert(out[size_t(q)].end(), rec, rec + rb);
      else
        g_.append_record(keep[k], out[size_t(q)]);
      sent[size_t(q)].push_back(k);
    }
  const std::vector<unsigned char> ghosts = mpi::exchange(comm_, out, rb, &recv_from_);
  arrived.insert(arrived.end(), ghosts.begin(), ghosts.end());
  GrainStorage next;
  next.load_kept_and_records(g_, keep, arrived.data(), uint32_t(arrived.size() / rb));
  next.cell_start.swap(g_.cell_start);
  next.cell_end.swap(g_.cell_end);
  g_ = std::move(next);
  const uint32_t n = g_.size();
  // 3. Sort and bin all of them; who owns which slot, and the slots of the ghost exchange.
  sort_and_bin(g_, grid_, false, sort_);
  std::vector<uint32_t> slot_of(n);
  owned_.assign(n, 0);
  for (uint32_t k = 0; k < n; ++k) {
    slot_of[sort_.order[k]] = k;
    owned_[k] = sort_.order[k] < n_own_ ? 1 : 0;
  }
  if (fluid_on_) keep_fluid_forces(keep);
  send_.assign(P, {});
  for (size_t q = 0; q < P; ++q)
    for (uint32_t k : sent[q]) send_[q].push_back(slot_of[k]);
  recv_.resize(n - n_own_);
  for (uint32_t j = 0; j < n - n_own_; ++j) recv_[j] = slot_of[n_own_ + j];
  // 4. The list of the owned grains over owned and ghost grains.
  mpi::collectively(comm_, [&] { build_verlet_list(g_.view(), grid_, half_skin_, list_, mask()); });
  list_valid_ = true;
  ++list_builds_;
}

// A kept grain's fluid force follows it to its new slot; an arrived one has none (0) until the
// step's fluid_.forces, which every step runs after its build. (A build before any step, of an
// upload at step > 0, has no arrivals among the owned grains: the upload put each on its brick's
// rank, so every file value stays.)
void SlabEngine::keep_fluid_forces(const std::vector<uint32_t>& keep) {
  const uint32_t n = g_.size();
  std::vector<Real> fx(n, 0), fy(n, 0), fz(n, 0);
  for (uint32_t k = 0; k < n; ++k) {
    const uint32_t from = sort_.order[k];  // index among the kept grains, then the records
    if (from >= keep.size()) continue;
    fx[k] = ffx_[keep[from]], fy[k] = ffy_[keep[from]], fz[k] = ffz_[keep[from]];
  }
  ffx_.swap(fx), ffy_.swap(fy), ffz_.swap(fz);
}

void SlabEngine::refresh_ghosts() {
  const GrainView v = g_.view();
  std::vector<std::vector<unsigned char>> out(static_cast<size_t>(ranks_));
  for (size_t q = 0; q < out.size(); ++q) {
    out[q].reserve(send_[q].size() * kGhostReals * sizeof(Real));
    for (uint32_t s : send_[q])
      for (const Real* a : {v.x, v.y, v.z, v.vx, v.vy, v.vz, v.wx, v.wy, v.wz}) put(out[q], a[s]);
  }
  const std::vector<unsigned char> in = mpi::exchange_known(comm_, out, kGhostReals * sizeof(Real), recv_from_);
  if (in.size() != recv_.size() * kGhostReals * sizeof(Real))
    throw std::logic_error("ghost exchange: " + std::to_string(in.size()) + " bytes for " +
                           std::to_string(recv_.size()) + " ghosts");
  const unsigned char* p = in.data();
  for (uint32_t s : recv_)
    for (Real* a : {v.x, v.y, v.z, v.vx, v.vy, v.vz, v.wx, v.wy, v.wz}) {
      a[s] = get<Real>(p);
      p += sizeof(Real);
    }
}

void SlabEngine::compute_contacts(Real dt) {
  SimParams p = params_;
  p.dt = dt;
  const GrainView v = g_.view();
  uint32_t max_seen = gather_grain_contacts(v, &list_, grid_, p, make_walls(p), mask());
  // The top wall's force: the grains' nonzero parts, summed in the chunked id-order shape one
  // rank runs (verlet_sum_of_nonzero_terms), so the bits of the sum over all grains. The largest
  // contact count travels with the parts.
  std::vector<unsigned char> mine;
  for (uint32_t s = 0; s < v.n; ++s)
    if (owned_[s] && v.wall_fz[s] != Real(0)) {
      put(mine, v.id[s]);
      put(mine, v.wall_fz[s]);
    }
  const std::vector<unsigned char> all = mpi::all_gather(comm_, mine, &max_seen);
  max_seen_ = max_seen;
  if (max_seen_ > uint32_t(p.max_contacts)) {  // the lowest id of the ranks' first overflowing grains
    uint32_t id = 0, count = 0;
    uint64_t key = UINT64_MAX;
    if (first_contact_overflow(v, p.max_contacts, mask(), &id, &count)) key = (uint64_t(id) << 32) | count;
    key = mpi::min_of(comm_, key);
    throw RunError(contact_overflow_message(uint32_t(key >> 32), uint32_t(key), p.max_contacts, step_));
  }
  constexpr size_t kPart = sizeof(uint32_t) + sizeof(Real);
  std::vector<std::pair<uint32_t, Real>> parts(all.size() / kPart);
  for (size_t k = 0; k < parts.size(); ++k)
    parts[k] = {get<uint32_t>(all.data() + k * kPart), get<Real>(all.data() + k * kPart + sizeof(uint32_t))};
  std::sort(parts.begin(), parts.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  params_.top.force = verlet_sum_of_nonzero_terms(parts.data(), parts.size(), n_total_);
}

}  // namespace tillsim
