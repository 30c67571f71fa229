#include "mpi/comm.h"

#include <algorithm>
#include <stdexcept>

namespace tillsim::mpi {

namespace {

// MPI counts are ints: a message past 2^31 elements stops the run instead of wrapping around.
int count_of(size_t n) {
  if (n > size_t(INT32_MAX)) throw RunError("an MPI message of more than 2^31 elements: use more ranks");
  return int(n);
}

// A contiguous type of `bytes` bytes (freed by the destructor).
struct Elem {
  MPI_Datatype t;
  explicit Elem(size_t bytes) {
    MPI_Type_contiguous(count_of(bytes), MPI_BYTE, &t);
    MPI_Type_commit(&t);
  }
  ~Elem() { MPI_Type_free(&t); }
  Elem(const Elem&) = delete;
  Elem& operator=(const Elem&) = delete;
};

std::vector<int> displacements(const std::vector<int>& counts, size_t* total) {
  std::vector<int> d(counts.size(), 0);
  size_t t = 0;
  for (size_t q = 0; q < counts.size(); ++q) {
    d[q] = count_of(t);
    t += size_t(counts[q]);
  }
  count_of(t);
  *total = t;
  return d;
}

}  // namespace

int rank_of(MPI_Comm c) {
  int r = 0;
  MPI_Comm_rank(c, &r);
  return r;
}

int size_of(MPI_Comm c) {
  int n = 1;
  MPI_Comm_size(c, &n);
  return n;
}

std::vector<unsigned char> exchange(MPI_Comm c, const std::vector<std::vector<unsigned char>>& out, size_t elem_bytes,
                                    std::vector<int>* from) {
  const int p = size_of(c);
  std::vector<int> send(size_t(p), 0), recv(size_t(p), 0);
  std::vector<unsigned char> packed;
  for (int q = 0; q < p; ++q) send[size_t(q)] = count_of(out[size_t(q)].size() / elem_bytes);
  for (int q = 0; q < p; ++q) packed.insert(packed.end(), out[size_t(q)].begin(), out[size_t(q)].end());
  MPI_Alltoall(send.data(), 1, MPI_INT, recv.data(), 1, MPI_INT, c);
  size_t n_send = 0, n_recv = 0;
  const std::vector<int> sd = displacements(send, &n_send), rd = displacements(recv, &n_recv);
  std::vector<unsigned char> in(n_recv * elem_bytes);
  const Elem e(elem_bytes);
  MPI_Alltoallv(packed.data(), send.data(), sd.data(), e.t, in.data(), recv.data(), rd.data(), e.t, c);
  if (from) *from = recv;
  return in;
}

std::vector<std::vector<unsigned char>> exchange_with(MPI_Comm c, const std::vector<int>& to,
                                                      const std::vector<std::vector<unsigned char>>& out,
                                                      const std::vector<int>& from,
                                                      const std::vector<size_t>& in_bytes) {
  constexpr int kTag = 7;  // the fluid's ghost columns (the only point-to-point messages)
  std::vector<std::vector<unsigned char>> in(from.size());
  std::vector<MPI_Request> req(from.size() + to.size(), MPI_REQUEST_NULL);
  for (size_t i = 0; i < from.size(); ++i) {
    in[i].resize(in_bytes[i]);
    MPI_Irecv(in[i].data(), count_of(in_bytes[i]), MPI_BYTE, from[i], kTag, c, &req[i]);
  }
  for (size_t i = 0; i < to.size(); ++i)
    MPI_Isend(out[i].data(), count_of(out[i].size()), MPI_BYTE, to[i], kTag, c, &req[from.size() + i]);
  MPI_Waitall(int(req.size()), req.data(), MPI_STATUSES_IGNORE);
  return in;
}

std::vector<unsigned char> exchange_known(MPI_Comm c, const std::vector<std::vector<unsigned char>>& out,
                                          size_t elem_bytes, const std::vector<int>& from) {
  const int p = size_of(c);
  std::vector<int> send(size_t(p), 0);
  std::vector<unsigned char> packed;
  for (int q = 0; q < p; ++q) send[size_t(q)] = count_of(out[size_t(q)].size() / elem_bytes);
  for (int q = 0; q < p; ++q) packed.insert(packed.end(), out[size_t(q)].begin(), out[size_t(q)].end());
  size_t n_send = 0, n_recv = 0;
  const std::vector<int> sd = displacements(send, &n_send), rd = displacements(from, &n_recv);
  std::vector<unsigned char> in(n_recv * elem_bytes);
  const Elem e(elem_bytes);
  MPI_Alltoallv(packed.data(), send.data(), sd.data(), e.t, in.data(), from.data(), rd.data(), e.t, c);
  return in;
}

std::vector<unsigned char> all_gather(MPI_Comm c, const std::vector<unsigned char>& mine, uint32_t* value) {
  const int p = size_of(c);
  const int32_t mine_meta[2] = {count_of(mine.size()), int32_t(*value)};
  std::vector<int32_t> meta(2 * size_t(p), 0);
  MPI_Allgather(mine_meta, 2, MPI_INT32_T, meta.data(), 2, MPI_INT32_T, c);
  std::vector<int> counts(size_t(p), 0);
  for (int q = 0; q < p; ++q) {
    counts[size_t(q)] = meta[2 * size_t(q)];
    *value = std::max(*value, uint32_t(meta[2 * size_t(q) + 1]));
  }
  size_t total = 0;
  const std::vector<int> d = displacements(counts, &total);
  std::vector<unsigned char> all(total);
  MPI_Allgatherv(mine.data(), mine_meta[0], MPI_BYTE, all.data(), counts.data(), d.data(), MPI_BYTE, c);
  return all;
}

std::vector<unsigned char> gather_to_root(MPI_Comm c, const std::vector<unsigned char>& mine, size_t elem_bytes) {
  const int p = size_of(c), r = rank_of(c);
  const int n = count_of(mine.size() / elem_bytes);
  std::vector<int> counts(size_t(p), 0);
  MPI_Gather(&n, 1, MPI_INT, counts.data(), 1, MPI_INT, 0, c);
  size_t total = 0;
  std::vector<int> d(size_t(p), 0);
  if (r == 0) d = displacements(counts, &total);
  std::vector<unsigned char> all(total * elem_bytes);
  const Elem e(elem_bytes);
  MPI_Gatherv(mine.data(), n, e.t, all.data(), counts.data(), d.data(), e.t, 0, c);
  return all;
}

bool any(MPI_Comm c, bool mine) {
  int v = mine ? 1 : 0, out = 0;
  MPI_Allreduce(&v, &out, 1, MPI_INT, MPI_LOR, c);
  return out != 0;
}

uint64_t min_of(MPI_Comm c, uint64_t mine) {
  uint64_t out = 0;
  MPI_Allreduce(&mine, &out, 1, MPI_UINT64_T, MPI_MIN, c);
  return out;
}

void agree_on_error(MPI_Comm c, ErrorKind kind, const std::string& message) {
  const int p = size_of(c);
  int mine = kind == ErrorKind::None ? p : rank_of(c), first = p;
  MPI_Allreduce(&mine, &first, 1, MPI_INT, MPI_MIN, c);
  if (first == p) return;
  int32_t k = int32_t(kind);
  int32_t len = int32_t(message.size());
  MPI_Bcast(&k, 1, MPI_INT32_T, first, c);
  MPI_Bcast(&len, 1, MPI_INT32_T, first, c);
  std::string msg = message;
  msg.resize(size_t(len));
  MPI_Bcast(msg.data(), len, MPI_CHAR, first, c);
  switch (ErrorKind(k)) {
    case ErrorKind::Input:
      throw InputError(msg);
    case ErrorKind::Run:
      throw RunError(msg);
    case ErrorKind::Memory:
      throw std::bad_alloc();
    default:
      throw std::runtime_error(msg);
  }
}

}  // namespace tillsim::mpi
