#include "tillsim/mpi/snapshot_io.h"

namespace tillsim::mpi {

IdBlock id_block(uint64_t n_total, int rank, int n_ranks) {
  // floor(n r / p) without the overflow of n r: (n / p) r + floor((n % p) r / p).
  auto start = [&](uint64_t r) {
    const uint64_t p = uint64_t(n_ranks);
    return n_total / p * r + n_total % p * r / p;
  };
  return {start(uint64_t(rank)), start(uint64_t(rank) + 1) - start(uint64_t(rank))};
}

std::vector<uint64_t> SnapshotBlock::ids() const {
  std::vector<uint64_t> out(state.grains.size());
  for (size_t i = 0; i < out.size(); ++i) out[i] = first + i;
  return out;
}

}  // namespace tillsim::mpi
