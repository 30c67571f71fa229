// Names of the backend options, both ways, from one table per option.
#include "tillsim/backend_options.h"

#include <sstream>
#include <utility>

#include "tillsim/error.h"

namespace tillsim {

namespace {

using Gather = BackendOptions::Gather;
using FluidSolve = BackendOptions::FluidSolve;
using WatchdogScan = BackendOptions::WatchdogScan;
using NeighbourList = BackendOptions::NeighbourList;

template <class E, size_t N>
using Table = std::pair<E, const char*>[N];

const Table<Gather, 5> kGathers = {{Gather::Auto, "auto"},
                                   {Gather::Thread, "thread"},
                                   {Gather::Warp, "warp"},
                                   {Gather::Lanes16, "lanes16"},
                                   {Gather::Lanes8, "lanes8"}};
const Table<FluidSolve, 4> kFluidSolves = {{FluidSolve::Auto, "auto"},
                                           {FluidSolve::Shared, "shared"},
                                           {FluidSolve::Block, "block"},
                                           {FluidSolve::Sweeps, "sweeps"}};
const Table<WatchdogScan, 2> kWatchdogScans = {{WatchdogScan::Device, "device"}, {WatchdogScan::Host, "host"}};
const Table<NeighbourList, 2> kNeighbourLists = {{NeighbourList::Cells, "cells"}, {NeighbourList::Verlet, "verlet"}};

template <class E, size_t N>
std::string name_of(const Table<E, N>& t, E e) {
  for (const auto& [value, name] : t)
    if (value == e) return name;
  return "?";
}

template <class E, size_t N>
std::string names_of(const Table<E, N>& t) {
  std::string s;
  for (const auto& entry : t) s += (s.empty() ? "" : ", ") + std::string(entry.second);
  return s;
}

template <class E, size_t N>
E parse(const Table<E, N>& t, const std::string& name, const char* flag) {
  for (const auto& [value, n] : t)
    if (name == n) return value;
  throw InputError(std::string(flag) + " '" + name + "': use one of " + names_of(t));
}

}  // namespace

std::string to_string(Gather g) { return name_of(kGathers, g); }
std::string to_string(FluidSolve f) { return name_of(kFluidSolves, f); }
std::string to_string(WatchdogScan w) { return name_of(kWatchdogScans, w); }
std::string to_string(NeighbourList l) { return name_of(kNeighbourLists, l); }

std::string gather_names() { return names_of(kGathers); }
std::string fluid_solve_names() { return names_of(kFluidSolves); }
std::string watchdog_scan_names() { return names_of(kWatchdogScans); }
std::string neighbour_list_names() { return names_of(kNeighbourLists); }

Gather parse_gather(const std::string& name) { return parse(kGathers, name, "--gather"); }
FluidSolve parse_fluid_solve(const std::string& name) { return parse(kFluidSolves, name, "--fluid-solve"); }
WatchdogScan parse_watchdog_scan(const std::string& name) { return parse(kWatchdogScans, name, "--watchdog-scan"); }
NeighbourList parse_neighbour_list(const std::string& name) { return parse(kNeighbourLists, name, "--neighbour-list"); }

RankGrid parse_rank_grid(const std::string& text) {
  const size_t x = text.find('x');
  auto count = [&](const std::string& part) {
    if (part.empty() || part.size() > 6 || part.find_first_not_of("0123456789") != std::string::npos) return 0;
    return std::stoi(part);
  };
  const RankGrid g =
      x == std::string::npos ? RankGrid{} : RankGrid{count(text.substr(0, x)), count(text.substr(x + 1))};
  if (!g.given())
    throw InputError("--ranks-xy '" + text +
                     "': give the MPI ranks along x and along y as PXxPY, each 1 or more, e.g. 2x2 for 4 ranks");
  return g;
}

std::string to_string(RankGrid g) { return std::to_string(g.x) + "x" + std::to_string(g.y); }

std::string rank_grid_problem(const BackendOptions& o) {
  if (!o.ranks_xy.given() || o.ranks_xy.ranks() == o.mpi_ranks) return {};
  const std::string n = std::to_string(o.ranks_xy.ranks());
  return "--ranks-xy " + to_string(o.ranks_xy) + " makes " + n + " bricks, but the run has " +
         std::to_string(o.mpi_ranks) + " MPI rank" + (o.mpi_ranks == 1 ? "" : "s") +
         ": give px x py = " + std::to_string(o.mpi_ranks) + ", or launch " + n + " ranks (mpirun -n " + n + ")";
}

std::string skin_problem(double skin) {
  if (skin > 0 && skin <= 1) return {};  // (false for NaN)
  std::ostringstream m;
  m << "--skin " << skin << ": the skin is a fraction of the largest grain diameter in (0, 1], e.g. 0.1";
  return m.str();
}

void check_backend_options(const std::string& kind, const BackendOptions& o) {
  if (o.mpi_ranks > 1) {
    const std::string ranks = std::to_string(o.mpi_ranks) + " MPI ranks";
    if (kind == "cuda")
      throw InputError("--backend cuda: the CUDA backend does not run decomposed over " + ranks +
                       " yet: use --backend cpu, or run on one rank without mpirun");
    if (o.neighbour_list != NeighbourList::Verlet)
      throw InputError("a run over " + ranks +
                       " needs --neighbour-list verlet (its force sums run in grain-id order, which gives the "
                       "single-rank run's bits): add --neighbour-list verlet");
  }
  const std::string grid = rank_grid_problem(o);
  if (!grid.empty()) throw InputError(grid);
  if (o.neighbour_list != NeighbourList::Verlet) return;
  const std::string why = skin_problem(o.skin);
  if (!why.empty()) throw InputError(why);
}

}  // namespace tillsim
