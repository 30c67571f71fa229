// Failures agreed on by every rank: a step that may fail on some ranks only is followed by one
// collective call that tells every rank whether any failed, so that no rank goes on into a
// collective call that the failed one will never make (which would hang the run). Every rank then
// throws the same error: the lowest failing rank's, with its type (InputError or RunError) and its
// one-line message.
#pragma once
#include <mpi.h>

#include <exception>
#include <string>
#include <utility>

namespace tillsim::mpi {

// Every rank calls this with what its step threw (nullptr: nothing). Throws on every rank when any
// rank failed; returns on every rank otherwise.
void throw_if_any_rank_failed(MPI_Comm comm, std::exception_ptr local_failure);

// Runs a local step (no collective calls inside) and agrees on its failure.
template <class F>
void on_every_rank(MPI_Comm comm, F&& step) {
  std::exception_ptr failure;
  try {
    std::forward<F>(step)();
  } catch (...) {
    failure = std::current_exception();
  }
  throw_if_any_rank_failed(comm, failure);
}

// The text of an MPI error code.
std::string mpi_error_text(int code);

}  // namespace tillsim::mpi
