// The few collective operations the decomposed backend is made of, over an MPI communicator.
// Only files under src/mpi/ include this (and <mpi.h>).
#pragma once
#include <mpi.h>

#include <cstddef>
#include <cstdint>
#include <exception>
#include <new>
#include <string>
#include <vector>

#include "tillsim/error.h"

namespace tillsim::mpi {

int rank_of(MPI_Comm c);
int size_of(MPI_Comm c);

// Elements of `elem_bytes` bytes each: out[q] goes to rank q; returns what every rank sent to this
// one, concatenated in source-rank order, and the count from each source in *from (if given).
std::vector<unsigned char> exchange(MPI_Comm c, const std::vector<std::vector<unsigned char>>& out, size_t elem_bytes,
                                    std::vector<int>* from = nullptr);
// The same when this rank already knows how many elements each rank sends it (from[q]): one
// collective call instead of two.
std::vector<unsigned char> exchange_known(MPI_Comm c, const std::vector<std::vector<unsigned char>>& out,
                                          size_t elem_bytes, const std::vector<int>& from);
// Point to point with the neighbours only: out[i] goes to rank to[i], and in[i] (of in_bytes[i]
// bytes, known to both sides) comes from rank from[i]. Each pair of ranks sends at most one
// message each way; no rank waits on a rank it exchanges nothing with.
std::vector<std::vector<unsigned char>> exchange_with(MPI_Comm c, const std::vector<int>& to,
                                                      const std::vector<std::vector<unsigned char>>& out,
                                                      const std::vector<int>& from,
                                                      const std::vector<size_t>& in_bytes);
// Every rank's bytes on every rank, concatenated in rank order; *value becomes the largest of
// the ranks' *value (carried by the same call, which saves one).
std::vector<unsigned char> all_gather(MPI_Comm c, const std::vector<unsigned char>& mine, uint32_t* value);
// Rank 0 gets every rank's elements (of elem_bytes each), concatenated in rank order.
std::vector<unsigned char> gather_to_root(MPI_Comm c, const std::vector<unsigned char>& mine, size_t elem_bytes);

bool any(MPI_Comm c, bool mine);
uint64_t min_of(MPI_Comm c, uint64_t mine);
// A trivially copyable value (e.g. SimParams) from rank 0 to every rank.
template <class T>
void broadcast(MPI_Comm c, T& v) {
  MPI_Bcast(&v, int(sizeof(T)), MPI_BYTE, 0, c);
}

// Kinds of error a rank can raise, so that every rank throws the same one.
enum class ErrorKind : int32_t { None = 0, Input = 1, Run = 2, Memory = 3, Other = 4 };
// Every rank throws the error of the lowest rank that had one (kind and message), or returns when
// no rank had one. Collective.
void agree_on_error(MPI_Comm c, ErrorKind kind, const std::string& message);

// f() on this rank, then agree_on_error: a local failure (a bad allocation, a list too large)
// becomes the same exception on every rank, so that none waits in a collective call for a rank
// that has left. f must make no collective call itself.
template <class F>
void collectively(MPI_Comm c, F&& f) {
  ErrorKind kind = ErrorKind::None;
  std::string msg;
  try {
    f();
  } catch (const InputError& e) {
    kind = ErrorKind::Input, msg = e.what();
  } catch (const RunError& e) {
    kind = ErrorKind::Run, msg = e.what();
  } catch (const std::bad_alloc&) {
    kind = ErrorKind::Memory, msg = "out of memory on MPI rank " + std::to_string(rank_of(c));
  } catch (const std::exception& e) {
    kind = ErrorKind::Other, msg = e.what();
  }
  agree_on_error(c, kind, msg);
}

}  // namespace tillsim::mpi
