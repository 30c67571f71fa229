#include "mpi/slab_layout.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace tillsim {

SlabLayout::SlabLayout(const Domain& d, int ranks, int32_t cells_x)
    : origin_(d.origin.x),
      length_(d.length.x),
      periodic_(d.periodic_x),
      ranks_(std::max(1, ranks)),
      cells_x_(std::max(0, cells_x)) {}

Real SlabLayout::lo(int q) const {
  if (cells_x_ > 0) return origin_ + length_ * Real(first_cell(q)) / Real(cells_x_);
  return origin_ + length_ * Real(q) / Real(ranks_);
}

int SlabLayout::owner(Real x) const {
  if (cells_x_ > 0) {
    // The cell as the fluid grid computes it (inv_h = n / L), clamped to the grid; then the last
    // slab whose first column is at or below it: first_cell(q) <= i  <=>  q <= ((i + 1) P - 1) / n.
    const Real u = (x - origin_) * (Real(cells_x_) / length_);
    if (!(u >= Real(0))) return 0;  // (also NaN)
    const int64_t i = u >= Real(cells_x_) ? cells_x_ - 1 : int64_t(u);
    return int(((i + 1) * ranks_ - 1) / cells_x_);
  }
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

SlabLayout slab_layout_of(const SimParams& p, int ranks) {
  return SlabLayout(p.domain, ranks, p.fluid.enabled ? p.fluid.nx : 0);
}

namespace {

// With the fluid grid: slabs of whole cells, the thinnest floor(n / P) cells wide, each at least
// the contact range; a grain's drift between list builds (half the skin) below half a cell, so
// that the eight cells of its fluid force lie within one ghost column of its slab.
std::string fluid_decomposition_problem(const State& s, const BackendOptions& o, const std::string& file) {
  const int p = o.mpi_ranks;
  const int32_t n = s.params.fluid.nx;
  const double h = double(s.params.domain.length.x) / double(n);
  const double range = double(decomposition_range(s, o.skin));
  const double half_skin = 0.5 * o.skin * range / (1 + o.skin);  // skin r_max, m
  char b[400];
  if (!(half_skin < 0.5 * h * (1 - 1e-9))) {
    std::snprintf(b, sizeof b,
                  ": --skin %.6g lets a grain drift %.6g m between list builds, half a fluid cell (fluid/grid: %d "
                  "cells of %.6g m along x) or more, which a decomposed fluid step cannot follow: use a smaller "
                  "--skin, or run it on one rank",
                  o.skin, half_skin, int(n), h);
    return file + b;
  }
  auto fits = [&](int ranks) { return double(n / ranks) * h >= range; };
  if (fits(p)) return {};
  int fit = p;
  while (fit > 1 && !fits(fit)) --fit;
  std::snprintf(b, sizeof b,
                ": %d MPI ranks cut the %d fluid cells along x (fluid/grid, %.6g m each) into slabs of whole cells, "
                "the thinnest %d cells = %.6g m wide, thinner than the contact range 2 r_max (1 + skin) = %.6g m: ",
                p, int(n), h, int(n / p), double(n / p) * h, range);
  return file + b + (fit > 1 ? "use at most " + std::to_string(fit) + " ranks" : "run it on one rank, without mpirun");
}

}  // namespace

std::string decomposition_problem(const State& s, const BackendOptions& o, const std::string& file) {
  const int p = o.mpi_ranks;
  if (p <= 1) return {};
  if (s.params.fluid.enabled) return fluid_decomposition_problem(s, o, file);
  const double range = double(decomposition_range(s, o.skin));
  const double width = double(s.params.domain.length.x) / p;
  if (width < range) {
    const int fit = std::max(1, int(std::floor(double(s.params.domain.length.x) / range)));
    char b[320];
    std::snprintf(b, sizeof b,
                  ": %d MPI ranks cut domain/length x = %.6g m into slabs %.6g m wide, thinner than the contact "
                  "range 2 r_max (1 + skin) = %.6g m: ",
                  p, double(s.params.domain.length.x), width, range);
    return file + b +
           (fit > 1 ? "use at most " + std::to_string(fit) + " ranks" : "run it on one rank, without mpirun");
  }
  return {};
}

}  // namespace tillsim
