#include "mpi/slab_layout.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>

namespace tillsim {

LayoutAxis::LayoutAxis(Real origin, Real length, bool periodic, int parts, int32_t cells)
    : origin_(origin), length_(length), periodic_(periodic), parts_(std::max(1, parts)), cells_(std::max(0, cells)) {}

Real LayoutAxis::lo(int a) const {
  if (cells_ > 0) return origin_ + length_ * Real(first_cell(a)) / Real(cells_);
  return origin_ + length_ * Real(a) / Real(parts_);
}

int LayoutAxis::owner(Real u) const {
  if (parts_ == 1) return 0;
  if (cells_ > 0) {
    // The cell as the fluid grid computes it (inv_h = n / L), clamped to the grid; then the last
    // part whose first cell is at or below it: first_cell(a) <= i  <=>  a <= ((i + 1) P - 1) / n.
    const Real v = (u - origin_) * (Real(cells_) / length_);
    if (!(v >= Real(0))) return 0;  // (also NaN)
    return part_of_cell(v >= Real(cells_) ? cells_ - 1 : int32_t(v));
  }
  const Real v = (u - origin_) / length_ * Real(parts_);
  if (!(v >= Real(0))) return 0;  // (also NaN)
  if (v >= Real(parts_)) return parts_ - 1;
  return int(v);
}

bool LayoutAxis::near(Real u, int a, Real range) const {
  if (parts_ == 1 || !(u == u)) return true;  // (a NaN grain is everyone's: the watchdog names it)
  const Real slack = length_ * Real(1e-9);
  const Real lo_a = lo(a) - range - slack, hi_a = lo(a + 1) + range + slack;
  if (u >= lo_a && u <= hi_a) return true;
  if (!periodic_) return (a == 0 && u < lo_a) || (a == parts_ - 1 && u > hi_a);
  return (u - length_ >= lo_a && u - length_ <= hi_a) || (u + length_ >= lo_a && u + length_ <= hi_a);
}

int LayoutAxis::step(int a, int d) const {
  if (parts_ == 1) return -1;
  const int b = a + d;
  if (b >= 0 && b < parts_) return b;
  return periodic_ ? (b + parts_) % parts_ : -1;
}

SlabLayout::SlabLayout(const Domain& d, int ranks, int32_t cells_x)
    : SlabLayout(d, RankGrid{std::max(1, ranks), 1}, cells_x, 0) {}

SlabLayout::SlabLayout(const Domain& d, RankGrid grid, int32_t cells_x, int32_t cells_y)
    : ax_(d.origin.x, d.length.x, d.periodic_x != 0, grid.x, cells_x),
      ay_(d.origin.y, d.length.y, d.periodic_y != 0, grid.y, cells_y) {}

bool SlabLayout::near(Real x, Real y, int q, Real range_x, Real range_y) const {
  if (!(x == x) || !(y == y)) return true;  // (a NaN grain is everyone's: the watchdog names it)
  return ax_.near(x, part_x(q), range_x) && ay_.near(y, part_y(q), range_y);
}

std::vector<int> SlabLayout::neighbours(int q) const {
  std::vector<int> out;
  const int a = part_x(q), b = part_y(q);
  for (int dy : {-1, 0, 1})
    for (int dx : {-1, 0, 1}) {
      const int na = dx == 0 ? a : ax_.step(a, dx), nb = dy == 0 ? b : ay_.step(b, dy);
      if (na < 0 || nb < 0) continue;
      const int r = rank(na, nb);
      if (r != q && std::find(out.begin(), out.end(), r) == out.end()) out.push_back(r);
    }
  return out;
}

Real decomposition_range(Real r_max, double skin) { return Real(2) * r_max * (Real(1) + Real(skin)); }

Real decomposition_range(const State& s, double skin) { return decomposition_range(largest_radius(s), skin); }

namespace {

// One axis as the grid choice sees it: its length and, with the fluid, its cells.
struct AxisSpec {
  const char* name;  // "x", "y"
  double length;     // m
  bool periodic;
  int32_t cells;  // of the fluid grid; 0: no fluid
  double h() const { return length / double(cells); }
  // The thinnest of `parts` parts, m (of whole cells with the fluid).
  double thinnest(int parts) const { return cells > 0 ? double(cells / parts) * h() : length / parts; }
  bool fits(int parts, double range) const { return parts == 1 || thinnest(parts) >= range; }
  // The most parts (1 or more, up to `most`) that each fit.
  int most(double range, int most) const {
    while (most > 1 && !fits(most, range)) --most;
    return std::max(1, most);
  }
  // The faces between parts that ghosts cross (the periodic wrap included).
  int cuts(int parts) const { return parts == 1 ? 0 : (periodic ? parts : parts - 1); }
};

struct Spec {
  AxisSpec x, y;
  double range;      // m
  double half_skin;  // m, skin r_max: a grain's drift between builds
};

Spec spec_of(const SimParams& p, Real r_max, double skin) {
  const bool fluid = p.fluid.enabled != 0;
  return Spec{{"x", double(p.domain.length.x), p.domain.periodic_x != 0, fluid ? p.fluid.nx : 0},
              {"y", double(p.domain.length.y), p.domain.periodic_y != 0, fluid ? p.fluid.ny : 0},
              double(decomposition_range(r_max, skin)),
              skin * double(r_max)};
}

// With the fluid, a grain's drift between list builds (half the skin) must stay below half a cell
// along a cut axis, so that the eight cells of its fluid force lie within one ghost layer.
bool drifts_too_far(const AxisSpec& a, const Spec& s) {
  return a.cells > 0 && !(s.half_skin < 0.5 * a.h() * (1 - 1e-9));
}

std::string drift_problem(const AxisSpec& a, const Spec& s, double skin) {
  char b[400];
  std::snprintf(b, sizeof b,
                "--skin %.6g lets a grain drift %.6g m between list builds, half a fluid cell (fluid/grid: %d cells "
                "of %.6g m along %s) or more, which a decomposed fluid step cannot follow: use a smaller --skin, or "
                "run it on one rank",
                skin, s.half_skin, int(a.cells), a.h(), a.name);
  return b;
}

// Why `parts` parts along a are too thin ("... thinner than the contact range ... m"), naming
// slabs when the other axis is not cut.
std::string thin_problem(const AxisSpec& a, int parts, bool slabs, const Spec& s) {
  const char* word = slabs ? "slabs" : "bricks";
  char b[400];
  if (a.cells > 0)
    std::snprintf(b, sizeof b,
                  "cut the %d fluid cells along %s (fluid/grid, %.6g m each) into %s of whole cells, the thinnest %d "
                  "cells = %.6g m wide, thinner than the contact range 2 r_max (1 + skin) = %.6g m",
                  int(a.cells), a.name, a.h(), word, int(a.cells / parts), a.thinnest(parts), s.range);
  else
    std::snprintf(b, sizeof b,
                  "cut domain/length %s = %.6g m into %s %.6g m wide, thinner than the contact range 2 r_max "
                  "(1 + skin) = %.6g m",
                  a.name, a.length, word, a.thinnest(parts), s.range);
  return b;
}

bool grid_runs(RankGrid g, const Spec& s) {
  return s.x.fits(g.x, s.range) && s.y.fits(g.y, s.range) && !(g.x > 1 && drifts_too_far(s.x, s)) &&
         !(g.y > 1 && drifts_too_far(s.y, s));
}

// The grid of n ranks with the least ghost surface that runs ({0, 0}: none).
RankGrid best_grid(int n, const Spec& s) {
  RankGrid best{};
  double best_cost = 0;
  for (int px = n; px >= 1; --px) {  // more parts along x first: a tie keeps the slabs
    if (n % px != 0 || !grid_runs({px, n / px}, s)) continue;
    const double cost = s.x.cuts(px) * s.y.length + s.y.cuts(n / px) * s.x.length;
    if (!best.given() || cost < best_cost * (1 - 1e-9)) best = {px, n / px}, best_cost = cost;
  }
  return best;
}

// "at most 1 rank fits", "at most n ranks fit".
std::string at_most_ranks_fit(int n) { return "at most " + std::to_string(n) + (n == 1 ? " rank fits" : " ranks fit"); }

// No grid of n ranks runs: the reason and the most ranks below n that do run.
std::string no_grid_problem(int n, const Spec& s, double skin) {
  if (drifts_too_far(s.x, s)) return drift_problem(s.x, s, skin);
  RankGrid fit{};
  for (int m = n - 1; m > 1 && !fit.given(); --m) fit = best_grid(m, s);
  const std::string fix = fit.given() ? "use at most " + std::to_string(fit.ranks()) + " ranks (" + to_string(fit) + ")"
                                      : "run it on one rank, without mpirun";
  // y cannot be cut (too short for two parts, or the skin lets a grain drift half a fluid cell
  // along it): the slabs' reason.
  if (s.y.most(s.range, n) == 1 || drifts_too_far(s.y, s))
    return std::to_string(n) + " MPI ranks " + thin_problem(s.x, n, true, s) + ": " + fix;
  char b[400];
  std::snprintf(b, sizeof b,
                "%d MPI ranks fit no grid of px x py bricks at least the contact range 2 r_max (1 + skin) = %.6g m "
                "wide (x takes at most %d, y at most %d): ",
                n, s.range, s.x.most(s.range, n), s.y.most(s.range, n));
  return b + fix;
}

// The given grid g does not run: why, and the grid that would.
std::string given_grid_problem(RankGrid g, const Spec& s, double skin) {
  for (const auto& [a, parts] : {std::pair{&s.x, g.x}, std::pair{&s.y, g.y}})
    if (parts > 1 && drifts_too_far(*a, s)) return "--ranks-xy " + to_string(g) + ": " + drift_problem(*a, s, skin);
  const RankGrid best = best_grid(int(g.ranks()), s);  // (g.ranks() is the job's rank count)
  const std::string fix = best.given() ? "leave --ranks-xy out for " + to_string(best) + ", which fits"
                                       : "leave --ranks-xy out, or run on fewer ranks";
  for (const auto& [a, parts] : {std::pair{&s.x, g.x}, std::pair{&s.y, g.y}})
    if (!a->fits(parts, s.range))
      return "--ranks-xy " + to_string(g) + " would " + thin_problem(*a, parts, (a == &s.x ? g.y : g.x) == 1, s) +
             ": " + at_most_ranks_fit(a->most(s.range, parts)) + " along " + a->name + "; " + fix;
  return {};
}

}  // namespace

RankGridChoice choose_rank_grid(const SimParams& p, Real r_max, const BackendOptions& o) {
  const int n = std::max(1, o.mpi_ranks);
  const Spec s = spec_of(p, r_max, o.skin);
  const std::string mismatch = rank_grid_problem(o);
  if (!mismatch.empty()) return {{}, mismatch};
  if (o.ranks_xy.given()) return {o.ranks_xy, n == 1 ? std::string() : given_grid_problem(o.ranks_xy, s, o.skin)};
  if (n == 1) return {{1, 1}, {}};
  const RankGrid best = best_grid(n, s);
  if (best.given()) return {best, {}};
  return {{}, no_grid_problem(n, s, o.skin)};
}

SlabLayout slab_layout_of(const SimParams& p, Real r_max, const BackendOptions& o) {
  const RankGridChoice c = choose_rank_grid(p, r_max, o);
  if (!c.problem.empty()) throw std::logic_error("no rank grid: " + c.problem);
  const bool fluid = p.fluid.enabled != 0;
  return SlabLayout(p.domain, c.grid, fluid ? p.fluid.nx : 0, fluid ? p.fluid.ny : 0);
}

std::string decomposition_problem(const State& s, const BackendOptions& o, const std::string& file) {
  if (o.mpi_ranks <= 1) return {};
  const RankGridChoice c = choose_rank_grid(s.params, largest_radius(s), o);
  return c.problem.empty() ? std::string() : file + ": " + c.problem;
}

}  // namespace tillsim
