#include "grain_exchange.h"

#include <algorithm>
#include <climits>
#include <cstring>
#include <tuple>
#include <type_traits>

#include "collective_error.h"
#include "tillsim/atomic_file.h"
#include "tillsim/error.h"

namespace tillsim::mpi {

namespace {

[[noreturn]] void bad_input(const std::string& path, const std::string& why) {
  throw_cannot_write(path, "collecting the snapshot's grains", why);
}

// A grain's record in the exchange: its id, its fields in table order (grain_fields.h), its
// per-grain fluid values, its contact count and contacts (partner, delta_t x, y, z).
struct RecordSize {
  size_t fixed = 0;    // bytes before the contacts
  size_t contact = 0;  // bytes of one contact
};

RecordSize record_size(FluidRows rows) {
  RecordSize r;
  r.fixed = 2 * sizeof(uint64_t) + (rows.force ? 3 : 0) * sizeof(Real) + (rows.load ? sizeof(Real) : 0);
  const GrainArrays none;
  for_each_grain_field(none, [&](const GrainFieldInfo&, const auto& a) {
    r.fixed += sizeof(typename std::decay_t<decltype(a)>::value_type);
  });
  r.contact = sizeof(uint32_t) + 3 * sizeof(Real);
  return r;
}

template <class T>
void put(unsigned char*& p, const T& v) {
  std::memcpy(p, &v, sizeof v);
  p += sizeof v;
}
template <class T>
void take(const unsigned char*& p, T& v) {
  std::memcpy(&v, p, sizeof v);
  p += sizeof v;
}

void pack_grain(const State& s, size_t i, uint64_t id, FluidRows rows, unsigned char*& p) {
  put(p, id);
  for_each_grain_field(s.grains, [&](const GrainFieldInfo&, const auto& a) { put(p, a[i]); });
  if (rows.force) put(p, s.fluid.grain_fx[i]), put(p, s.fluid.grain_fy[i]), put(p, s.fluid.grain_fz[i]);
  if (rows.load) put(p, s.fluid.grain_load[i]);
  const ContactHistory& h = s.history;
  put(p, uint64_t(h.offset[i + 1] - h.offset[i]));
  for (uint64_t k = h.offset[i]; k < h.offset[i + 1]; ++k)
    put(p, h.partner[k]), put(p, h.dx[k]), put(p, h.dy[k]), put(p, h.dz[k]);
}

// The first rank of every block and n_total after them: rank r's block is [starts[r], starts[r+1]).
std::vector<uint64_t> block_starts(uint64_t n_total, int n_ranks) {
  std::vector<uint64_t> starts(size_t(n_ranks) + 1);
  for (int r = 0; r <= n_ranks; ++r) starts[size_t(r)] = r == n_ranks ? n_total : id_block(n_total, r, n_ranks).first;
  return starts;
}

int rank_of(const std::vector<uint64_t>& starts, uint64_t id) {
  return int(std::upper_bound(starts.begin(), starts.end(), id) - starts.begin()) - 1;
}

// The records of this rank's grains, grouped by the rank of their block; counts[r]: bytes for r.
std::vector<unsigned char> pack_by_block(const State& local, const std::vector<uint64_t>& ids, uint64_t n_total,
                                         FluidRows rows, int n_ranks, std::vector<int>& counts,
                                         const std::string& path) {
  const RecordSize rs = record_size(rows);
  const std::vector<uint64_t> starts = block_starts(n_total, n_ranks);
  std::vector<uint64_t> bytes(size_t(n_ranks), 0);
  for (size_t i = 0; i < ids.size(); ++i)
    bytes[size_t(rank_of(starts, ids[i]))] +=
        rs.fixed + rs.contact * (local.history.offset[i + 1] - local.history.offset[i]);
  std::vector<uint64_t> at(size_t(n_ranks) + 1, 0);
  for (int r = 0; r < n_ranks; ++r) at[size_t(r) + 1] = at[size_t(r)] + bytes[size_t(r)];
  if (at.back() > uint64_t(INT_MAX))
    bad_input(path, "this rank's grains take " + std::to_string(at.back()) +
                        " bytes, more than the 2 GiB one exchange can move: use more ranks");
  counts.assign(bytes.begin(), bytes.end());
  std::vector<unsigned char> buf(size_t(at.back()));
  for (size_t i = 0; i < ids.size(); ++i) {
    unsigned char* p = buf.data() + at[size_t(rank_of(starts, ids[i]))];
    unsigned char* const start = p;
    pack_grain(local, i, ids[i], rows, p);
    at[size_t(rank_of(starts, ids[i]))] += uint64_t(p - start);
  }
  return buf;
}

// The received records into block (grains in id order, first = the block's first id).
void unpack_block(const std::vector<unsigned char>& buf, IdBlock b, FluidRows rows, State& block,
                  const std::string& path) {
  const RecordSize rs = record_size(rows);
  constexpr size_t kNone = SIZE_MAX;
  std::vector<size_t> where(size_t(b.count), kNone);
  uint64_t contacts = 0;
  for (size_t pos = 0; pos < buf.size();) {
    const unsigned char* p = buf.data() + pos;
    uint64_t id = 0, n = 0;
    take(p, id);
    std::memcpy(&n, buf.data() + pos + rs.fixed - sizeof n, sizeof n);
    if (id < b.first || id - b.first >= b.count)
      bad_input(path, "internal error: grain " + std::to_string(id) + " arrived outside the block");
    size_t& w = where[size_t(id - b.first)];
    if (w != kNone) bad_input(path, "grain " + std::to_string(id) + " is owned twice (by two ranks, or twice by one)");
    w = pos;
    contacts += n;
    pos += rs.fixed + size_t(n) * rs.contact;
  }
  for (size_t i = 0; i < where.size(); ++i)
    if (where[i] == kNone) bad_input(path, "grain " + std::to_string(b.first + i) + " is owned by no rank");

  const size_t n = size_t(b.count);
  block.grains.resize(n);
  ContactHistory& h = block.history;
  h.clear_for(n);
  h.partner.resize(size_t(contacts)), h.dx.resize(size_t(contacts)), h.dy.resize(size_t(contacts)),
      h.dz.resize(size_t(contacts));
  FluidState& f = block.fluid;
  f.grain_fx.assign(rows.force ? n : 0, Real(0)), f.grain_fy.assign(rows.force ? n : 0, Real(0));
  f.grain_fz.assign(rows.force ? n : 0, Real(0)), f.grain_load.assign(rows.load ? n : 0, Real(0));
  uint64_t k = 0;
  for (size_t i = 0; i < n; ++i) {
    const unsigned char* p = buf.data() + where[i] + sizeof(uint64_t);
    for_each_grain_field(block.grains, [&](const GrainFieldInfo&, auto& a) { take(p, a[i]); });
    if (rows.force) take(p, f.grain_fx[i]), take(p, f.grain_fy[i]), take(p, f.grain_fz[i]);
    if (rows.load) take(p, f.grain_load[i]);
    uint64_t m = 0;
    take(p, m);
    for (uint64_t c = 0; c < m; ++c, ++k) take(p, h.partner[k]), take(p, h.dx[k]), take(p, h.dy[k]), take(p, h.dz[k]);
    h.offset[i + 1] = k;
  }
}

}  // namespace

void check_owned_grains(const std::string& path, const State& local, const std::vector<uint64_t>& ids, uint64_t n_total,
                        FluidRows rows) {
  const size_t n = local.grains.size();
  if (n_total > uint64_t(kWallPartnerBase))
    bad_input(path, std::to_string(n_total) + " grains, more than the " + std::to_string(kWallPartnerBase) +
                        " that grain ids (u32) allow");
  if (ids.size() != n)
    bad_input(path, "a rank passes " + std::to_string(ids.size()) + " ids for " + std::to_string(n) + " grains");
  for_each_grain_field(local.grains, [&](const GrainFieldInfo& f, const auto& a) {
    if (a.size() != n)
      bad_input(path, std::string("grains.") + f.member + " has " + std::to_string(a.size()) + " entries for " +
                          std::to_string(n) + " grains");
  });
  for (uint64_t id : ids)
    if (id >= n_total)
      bad_input(path, "grain id " + std::to_string(id) + " is not below the " + std::to_string(n_total) + " grains");
  const ContactHistory& h = local.history;
  const size_t m = h.partner.size();
  bool ok = h.offset.size() == n + 1 && h.offset[0] == 0 && h.offset[n] == m && h.dx.size() == m && h.dy.size() == m &&
            h.dz.size() == m;
  for (size_t i = 0; ok && i < n; ++i) ok = h.offset[i] <= h.offset[i + 1];
  if (!ok)
    bad_input(path, "a rank's contact history is not compressed rows over its grains (offsets 0.." + std::to_string(m) +
                        ", one per grain and one more)");
  const FluidState& f = local.fluid;
  for (const auto& [a, present, name] : {std::tuple{&f.grain_fx, rows.force, "fluid.grain_fx"},
                                         {&f.grain_fy, rows.force, "fluid.grain_fy"},
                                         {&f.grain_fz, rows.force, "fluid.grain_fz"},
                                         {&f.grain_load, rows.load, "fluid.grain_load"}})
    if (a->size() != (present ? n : 0))
      bad_input(path, std::string(name) + " has " + std::to_string(a->size()) + " entries for " + std::to_string(n) +
                          " grains (every rank with grains must give it, or none)");
}

void gather_id_block(MPI_Comm comm, const std::string& path, const State& local, const std::vector<uint64_t>& ids,
                     uint64_t n_total, FluidRows rows, State& block) {
  int rank = 0, size = 1;
  MPI_Comm_rank(comm, &rank);
  MPI_Comm_size(comm, &size);
  std::vector<int> send_counts, recv_counts(size_t(size), 0);
  std::vector<unsigned char> send;
  on_every_rank(comm, [&] { send = pack_by_block(local, ids, n_total, rows, size, send_counts, path); });
  MPI_Alltoall(send_counts.data(), 1, MPI_INT, recv_counts.data(), 1, MPI_INT, comm);
  std::vector<int> send_at(size_t(size), 0), recv_at(size_t(size), 0);
  uint64_t recv_total = 0;
  for (int r = 0; r < size; ++r) {
    if (r) send_at[size_t(r)] = send_at[size_t(r) - 1] + send_counts[size_t(r) - 1];
    recv_at[size_t(r)] = int(std::min<uint64_t>(recv_total, INT_MAX));
    recv_total += uint64_t(recv_counts[size_t(r)]);
  }
  on_every_rank(comm, [&] {
    if (recv_total > uint64_t(INT_MAX))
      bad_input(path, "a rank's id block takes " + std::to_string(recv_total) +
                          " bytes, more than the 2 GiB one exchange can move: use more ranks");
  });
  std::vector<unsigned char> received(size_t(recv_total), 0);
  MPI_Alltoallv(send.data(), send_counts.data(), send_at.data(), MPI_BYTE, received.data(), recv_counts.data(),
                recv_at.data(), MPI_BYTE, comm);
  on_every_rank(comm, [&] { unpack_block(received, id_block(n_total, rank, size), rows, block, path); });
}

}  // namespace tillsim::mpi
