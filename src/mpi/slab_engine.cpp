#include "mpi/slab_engine.h"

#include <algorithm>
#include <cstring>
#include <type_traits>
#include <utility>

#include "cpu_backend.h"
#include "mpi/comm.h"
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
  UploadHeader h;
  std::vector<std::vector<unsigned char>> out(static_cast<size_t>(ranks_));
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
  half_skin_ = Real(options_.skin) * h.r_max;
  range_ = Real(2) * (h.r_max + half_skin_);
  layout_ = SlabLayout(params_.domain, ranks_);
  const size_t rb = GrainStorage::record_bytes(params_.max_contacts);
  mpi::collectively(comm_, [&] {
    grid_ = make_contact_grid(params_, h.r_max, true, options_.skin);
    if (rank_ != 0) return;
    GrainStorage all;
    all.load(*s);
    const GrainView v = all.view();
    for (uint32_t k = 0; k < v.n; ++k) all.append_record(k, out[size_t(layout_.owner(v.x[k]))]);
  });
  const std::vector<unsigned char> mine = mpi::exchange(comm_, out, rb);
  n_own_ = uint32_t(mine.size() / rb);
  g_.load_records(mine.data(), n_own_, params_.max_contacts);
  g_.cell_start.assign(grid_.n_cells(), 0);
  g_.cell_end.assign(grid_.n_cells(), 0);
  owned_.assign(n_own_, 1);
  send_.assign(size_t(ranks_), {});
  recv_.clear();
  recv_from_.assign(static_cast<size_t>(ranks_), 0);
  list_valid_ = false;
  list_builds_ = 0;
  max_seen_ = 0;
  if (step_ == 0) {  // the forces at t = 0, as CpuBackend::upload
    const OmpThreadScope scope(options_.threads);
    redistribute();
    compute_contacts(Real(0));
  }
}

void SlabEngine::gather(State* s) {
  const size_t rb = GrainStorage::record_bytes(params_.max_contacts);
  std::vector<unsigned char> mine;
  mine.reserve(size_t(n_own_) * rb);
  for (uint32_t k = 0; k < g_.size(); ++k)
    if (owned_[k]) g_.append_record(k, mine);
  const std::vector<unsigned char> all = mpi::gather_to_root(comm_, mine, rb);
  if (rank_ != 0) return;
  GrainStorage every;  // ids 0..n-1: store() writes them in id order
  every.load_records(all.data(), uint32_t(all.size() / rb), params_.max_contacts);
  every.store(*s);
  s->params.top = params_.top;
  s->time.t = t_;
  s->time.step = step_;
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
  const bool rebuild =
      !list_valid_ || mpi::any(comm_, verlet_list_too_old(g_.view(), list_, grid_, half_skin_, mask()));
  if (rebuild)
    redistribute();
  else
    refresh_ghosts();
  compute_contacts(params_.dt);
  ++step_;
  t_ = clock_step(t_, params_.dt);
  top_wall_half_kick(params_.top, t_, area, Real(0.5) * params_.dt);
  finish_kick_grains(g_.view(), params_, mask());
}

void SlabEngine::redistribute() {
  const size_t rb = GrainStorage::record_bytes(params_.max_contacts);
  const size_t P = size_t(ranks_);
  // 1. Migration: each owned grain that has left the slab to the rank of its slab, with its
  // history; the others stay where they are (keep).
  std::vector<std::vector<unsigned char>> out(P);
  std::vector<uint32_t> keep;
  keep.reserve(n_own_);
  const GrainView v = g_.view();
  for (uint32_t k = 0; k < v.n; ++k) {
    if (!owned_[k]) continue;
    const int q = layout_.owner(v.x[k]);
    if (q == rank_)
      keep.push_back(k);
    else
      g_.append_record(k, out[size_t(q)]);
  }
  std::vector<unsigned char> arrived = mpi::exchange(comm_, out, rb);
  const uint32_t n_kept = uint32_t(keep.size());
  n_own_ = n_kept + uint32_t(arrived.size() / rb);
  // 2. Ghosts: a copy of every owned grain (kept ones k < n_kept, then the arrived ones) within
  // the range of a neighbour's slab, to it.
  std::vector<std::vector<uint32_t>> sent(P);
  for (auto& o : out) o.clear();
  for (int q : layout_.neighbours(rank_))
    for (uint32_t k = 0; k < n_own_; ++k) {
      const unsigned char* rec = k < n_kept ? nullptr : arrived.data() + size_t(k - n_kept) * rb;
      const Real x = rec ? GrainStorage::record_x(rec) : v.x[keep[k]];
      if (!layout_.near(x, q, range_)) continue;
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
