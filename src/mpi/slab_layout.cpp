#include "mpi/slab_layout.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace tillsim {

SlabLayout::SlabLayout(const Domain& d, int ranks)
    : origin_(d.origin.x), length_(d.length.x), periodic_(d.periodic_x), ranks_(std::max(1, ranks)) {}

int SlabLayout::owner(Real x) const {
  const Real u = (x - origin_) / length_ * Real(ranks_);
  if (!(u >= Real(0))) return 0;  // (also NaN)
  if (u >= Real(ranks_)) return ranks_ - 1;
  return int(u);
}

bool SlabLayout::near(Real x, int q, Real range) const {
  const Real slack = length_ * Real(1e-9);
  const Real a = lo(q) - range - slack, b = lo(q + 1) + range + slack;
  if (!(x == x)) return true;  // a NaN grain is everyone's (the watchdog names it)
  if (x >= a && x <= b) return true;
  if (!periodic_) return (q == 0 && x < a) || (q == ranks_ - 1 && x > b);
  return (x - length_ >= a && x - length_ <= b) || (x + length_ >= a && x + length_ <= b);
}

std::vector<int> SlabLayout::neighbours(int q) const {
  std::vector<int> out;
  auto add = [&](int r) {
    if (r < 0 || r >= ranks_) {
      if (!periodic_) return;
      r = (r + ranks_) % ranks_;
    }
    if (r != q && std::find(out.begin(), out.end(), r) == out.end()) out.push_back(r);
  };
  add(q - 1);
  add(q + 1);
  return out;
}

Real decomposition_range(const State& s, double skin) {
  Real r_max = 0;
  for (Real r : s.grains.radius) r_max = std::max(r_max, r);
  return Real(2) * r_max * (Real(1) + Real(skin));
}

std::string decomposition_problem(const State& s, const BackendOptions& o, const std::string& file) {
  const int p = o.mpi_ranks;
  if (p <= 1) return {};
  if (s.params.fluid.enabled)
    return file + ": fluid/enabled = 1: the pore-pressure stage does not run decomposed over several MPI ranks "
                  "yet (" + std::to_string(p) + " ranks given); run it on one rank, without mpirun";
  const double range = double(decomposition_range(s, o.skin));
  const double width = double(s.params.domain.length.x) / p;
  if (width < range) {
    const int fit = std::max(1, int(std::floor(double(s.params.domain.length.x) / range)));
    char b[320];
    std::snprintf(b, sizeof b,
                  ": %d MPI ranks cut domain/length x = %.6g m into slabs %.6g m wide, thinner than the contact "
                  "range 2 r_max (1 + skin) = %.6g m: ",
                  p, double(s.params.domain.length.x), width, range);
    return file + b + (fit > 1 ? "use at most " + std::to_string(fit) + " ranks" : "run it on one rank, without mpirun");
  }
  return {};
}

}  // namespace tillsim
