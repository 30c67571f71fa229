#include "mpi/rank_reductions.h"

#include <cstring>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

#include "mpi/comm.h"

namespace tillsim::mpi {

namespace {

static_assert(std::is_trivially_copyable_v<WatchdogReport>, "a watchdog report travels as bytes");

// The ExactSums of GrainSums, in one order.
std::vector<ExactSum*> exact_parts(GrainSums& g) {
  return {&g.ke_translational, &g.ke_rotational, &g.volume, &g.free_two_e, &g.free_mass};
}

MPI_Datatype real_type() { return sizeof(Real) == sizeof(double) ? MPI_DOUBLE : MPI_FLOAT; }

}  // namespace

GrainSums sum_over_ranks(MPI_Comm c, const GrainSums& mine) {
  GrainSums g = mine;
  // Every exact sum's words (normalized: their sum over any number of ranks fits an int64),
  // then the counts; one integer sum of them all.
  std::vector<int64_t> words;
  for (ExactSum* e : exact_parts(g)) {
    const ExactSum::Words w = e->words();
    words.insert(words.end(), w.begin(), w.end());
  }
  words.push_back(int64_t(g.contacts));
  words.push_back(int64_t(g.grains));
  std::vector<int64_t> total(words.size());
  MPI_Allreduce(words.data(), total.data(), int(words.size()), MPI_INT64_T, MPI_SUM, c);
  size_t at = 0;
  for (ExactSum* e : exact_parts(g)) {
    ExactSum::Words w;
    for (int64_t& x : w) x = total[at++];
    *e = ExactSum::from_words(w);
  }
  g.contacts = uint64_t(total[at++]);
  g.grains = uint64_t(total[at++]);
  double highest = g.highest;  // (-inf on a rank without grains; NaN tops were left out)
  MPI_Allreduce(&mine.highest, &highest, 1, MPI_DOUBLE, MPI_MAX, c);
  g.highest = highest;
  return g;
}

Real max_over_ranks(MPI_Comm c, Real mine) {
  Real m = mine;
  MPI_Allreduce(&mine, &m, 1, real_type(), MPI_MAX, c);
  return m;
}

WatchdogReport report_of_the_rank_that_has_it(MPI_Comm c, const WatchdogReport& mine, bool has_it) {
  std::vector<unsigned char> bytes;
  if (has_it) {
    const auto* p = reinterpret_cast<const unsigned char*>(&mine);
    bytes.assign(p, p + sizeof(WatchdogReport));
  }
  uint32_t unused = 0;
  const std::vector<unsigned char> all = all_gather(c, bytes, &unused);
  WatchdogReport r = mine;
  if (all.size() != sizeof(WatchdogReport))
    throw std::logic_error("watchdog: " + std::to_string(all.size() / sizeof(WatchdogReport)) +
                           " ranks hold the grain of the report, not one");
  std::memcpy(&r, all.data(), sizeof r);
  return r;
}

}  // namespace tillsim::mpi
