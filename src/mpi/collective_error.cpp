#include "collective_error.h"

#include <cstring>
#include <string>
#include <vector>

#include "tillsim/error.h"

namespace tillsim::mpi {

namespace {

// How a failure is passed between ranks: its type and message.
enum FailureKind : int { kInput = 1, kRun = 2 };

std::pair<int, std::string> describe(std::exception_ptr e) {
  try {
    std::rethrow_exception(e);
  } catch (const InputError& x) {
    return {kInput, x.what()};
  } catch (const RunError& x) {
    return {kRun, x.what()};
  } catch (const std::exception& x) {
    return {kRun, std::string("internal error: ") + x.what()};
  } catch (...) {
    return {kRun, "internal error: an unknown exception"};
  }
}

}  // namespace

void throw_if_any_rank_failed(MPI_Comm comm, std::exception_ptr local_failure, Detail detail) {
  int rank = 0, size = 1;
  MPI_Comm_rank(comm, &rank);
  MPI_Comm_size(comm, &size);
  // The least key wins: specific failures by rank, then generic ones by rank, then none.
  const int mine = !local_failure ? 2 * size : detail == Detail::kGeneric ? size + rank : rank;
  int least = 2 * size;
  MPI_Allreduce(&mine, &least, 1, MPI_INT, MPI_MIN, comm);
  if (least == 2 * size) return;
  const int first = least % size;
  std::pair<int, std::string> f{kRun, ""};
  if (rank == first) f = describe(local_failure);
  int head[2] = {f.first, int(f.second.size())};
  MPI_Bcast(head, 2, MPI_INT, first, comm);
  std::vector<char> text(static_cast<size_t>(head[1]));
  if (rank == first) text.assign(f.second.begin(), f.second.end());
  MPI_Bcast(text.data(), head[1], MPI_CHAR, first, comm);
  const std::string message(text.begin(), text.end());
  if (head[0] == kInput) throw InputError(message);
  throw RunError(message);
}

std::string mpi_error_text(int code) {
  char text[MPI_MAX_ERROR_STRING];
  int len = 0;
  if (MPI_Error_string(code, text, &len) != MPI_SUCCESS) return "MPI error " + std::to_string(code);
  return std::string(text, size_t(len));
}

MpiFailure mpi_failure(int code, const std::function<int()>& probe) {
  MpiFailure f{mpi_error_text(code), Detail::kSpecific};
  int cls = MPI_ERR_UNKNOWN;
  if (MPI_Error_class(code, &cls) != MPI_SUCCESS) cls = MPI_ERR_UNKNOWN;
  if (cls != MPI_ERR_OTHER && cls != MPI_ERR_UNKNOWN && cls != MPI_ERR_INTERN && cls != MPI_ERR_IO) return f;
  const int err = probe ? probe() : 0;
  if (err == 0) {
    f.detail = Detail::kGeneric;
    return f;
  }
  f.text = std::string(std::strerror(err)) + "; " + f.text;
  return f;
}

}  // namespace tillsim::mpi
