// Failures agreed on by every rank: a step that may fail on some ranks only is followed by one
// collective call that tells every rank whether any failed, so that no rank goes on into a
// collective call that the failed one will never make (which would hang the run). Every rank then
// throws the same error: the lowest failing rank's, with its type (InputError or RunError) and its
// one-line message; a failure that names no cause (Detail::kGeneric) gives way to a later rank's
// that does.
#pragma once
#include <mpi.h>

#include <exception>
#include <functional>
#include <string>
#include <utility>

namespace tillsim::mpi {

// How much a failure says of its cause: kGeneric for a text that names none (an MPI code of the
// classes MPI_ERR_OTHER, MPI_ERR_UNKNOWN, MPI_ERR_INTERN, MPI_ERR_IO).
enum class Detail : int { kSpecific = 0, kGeneric = 1 };

// Every rank calls this with what its step threw (nullptr: nothing). Throws on every rank when any
// rank failed; returns on every rank otherwise.
void throw_if_any_rank_failed(MPI_Comm comm, std::exception_ptr local_failure, Detail detail = Detail::kSpecific);

// Runs a local step (no collective calls inside) and agrees on its failure.
template <class F>
void on_every_rank(MPI_Comm comm, F&& step, Detail detail = Detail::kSpecific) {
  std::exception_ptr failure;
  try {
    std::forward<F>(step)();
  } catch (...) {
    failure = std::current_exception();
  }
  throw_if_any_rank_failed(comm, failure, detail);
}

// The text of an MPI error code.
std::string mpi_error_text(int code);

// Why an MPI call failed with `code` (not MPI_SUCCESS): its text, and when that names no cause (an
// MPI_ERR_OTHER of Open MPI's I/O layer hides the errno of its POSIX call), the text of the errno
// that `probe` gives (0: none), trying the same thing in POSIX, before it.
struct MpiFailure {
  std::string text;
  Detail detail = Detail::kSpecific;
};
MpiFailure mpi_failure(int code, const std::function<int()>& probe);

}  // namespace tillsim::mpi
