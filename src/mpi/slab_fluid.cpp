#include "mpi/slab_fluid.h"

#include <algorithm>
#include <cstring>
#include <stdexcept>
#include <string>
#include <utility>

#include "mpi/comm.h"
#include "tillsim/error.h"

namespace tillsim {

namespace {

// Index i wrapped onto an axis of n cells (periodic), or -1 beyond a bounded end.
int32_t wrapped_or_none(int32_t i, int32_t n, bool periodic) {
  if (i >= 0 && i < n) return i;
  if (!periodic) return -1;
  return (i + n) % n;
}

// The rank whose brick holds column (i, j).
int column_owner(const SlabLayout& l, int32_t i, int32_t j) {
  return l.rank(l.x().part_of_cell(i), l.y().part_of_cell(j));
}

// The columns (i, j) of brick q: x in [i0, i1), y in [j0, j1).
struct BrickColumns {
  int32_t i0, i1, j0, j1;
};
BrickColumns columns_of(const SlabLayout& l, int q) {
  const int a = l.part_x(q), b = l.part_y(q);
  return {l.x().first_cell(a), l.x().first_cell(a + 1), l.y().first_cell(b), l.y().first_cell(b + 1)};
}

// The ghost columns of rank q, as i + nx j, ascending: the columns of other ranks next to one of
// its own across a face, and with `corners` across an edge (diagonally) too, wrapped on a
// periodic axis.
std::vector<uint32_t> ghost_columns(const SlabLayout& l, const FluidGrid& g, int q, bool corners) {
  const BrickColumns b = columns_of(l, q);
  std::vector<uint32_t> out;
  for (int32_t j = b.j0; j < b.j1; ++j)
    for (int32_t i = b.i0; i < b.i1; ++i)
      for (int32_t dj = -1; dj <= 1; ++dj)
        for (int32_t di = -1; di <= 1; ++di) {
          if ((di == 0 && dj == 0) || (!corners && di != 0 && dj != 0)) continue;
          const int32_t ni = wrapped_or_none(i + di, g.nx, g.periodic_x != 0);
          const int32_t nj = wrapped_or_none(j + dj, g.ny, g.periodic_y != 0);
          if (ni < 0 || nj < 0 || column_owner(l, ni, nj) == q) continue;
          out.push_back(uint32_t(ni) + uint32_t(g.nx) * uint32_t(nj));
        }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

// f(c) for each cell of brick q: its columns (j, then i ascending), each bottom to top.
template <class F>
void for_brick_cells(const SlabLayout& l, const FluidGrid& g, int q, F&& f) {
  const BrickColumns b = columns_of(l, q);
  for (int32_t j = b.j0; j < b.j1; ++j)
    for (int32_t i = b.i0; i < b.i1; ++i)
      for (int32_t k = 0; k < g.nz; ++k) f(fluid_index(i, j, k, g));
}

}  // namespace

void SlabFluid::begin(MPI_Comm comm, const SimParams& p, const SlabLayout& layout, FluidArrays staged,
                      int32_t unconverged, Real round_off_floor) {
  comm_ = comm;
  rank_ = mpi::rank_of(comm);
  ranks_ = mpi::size_of(comm);
  grid_ = make_fluid_grid(p);
  fp_ = p.fluid;
  layout_ = layout;
  // What each rank needs of this one, and this one of each rank, for both kinds of exchange.
  const uint32_t nx = uint32_t(grid_.nx);
  for (int w : {kFaces, kFacesAndCorners}) {
    give_[w].assign(size_t(ranks_), {});
    take_[w].assign(size_t(ranks_), {});
    take_cells_[w].assign(size_t(ranks_), 0);
    for (int q = 0; q < ranks_; ++q)
      for (uint32_t c : ghost_columns(layout_, grid_, q, w == kFacesAndCorners)) {
        const int owner = column_owner(layout_, int32_t(c % nx), int32_t(c / nx));
        if (owner == rank_) give_[w][size_t(q)].push_back(c);
        if (q == rank_) take_[w][size_t(owner)].push_back(c);
      }
    for (int q = 0; q < ranks_; ++q) take_cells_[w][size_t(q)] = int(take_[w][size_t(q)].size()) * grid_.nz;
  }
  const BrickColumns b = columns_of(layout_, rank_);
  owned_.clear();
  for (int32_t k = 0; k < grid_.nz; ++k)
    for (int32_t j = b.j0; j < b.j1; ++j)
      for (int32_t i = b.i0; i < b.i1; ++i) owned_.push_back(fluid_index(i, j, k, grid_));
  c_.take(std::move(staged), grid_.n_cells());
  log_.reset(unconverged, round_off_floor);
}

FluidView SlabFluid::view() { return c_.view(grid_.n_cells()); }

// As CpuBackend's fluid loops: one thread below kFluidParallelCells owned cells (a parallel region
// per sweep costs more than it saves), except the grain -> grid gather.
constexpr size_t kFluidParallelCells = 4096;
#pragma omp declare reduction(jmax:JacobiResidual                                   \
                              : omp_out = jacobi_residual_combine(omp_out, omp_in)) \
    initializer(omp_priv = JacobiResidual{})

template <class F>
void SlabFluid::for_owned(F&& f) const {
  const int64_t n = int64_t(owned_.size());
#pragma omp parallel for schedule(static) if (owned_.size() >= kFluidParallelCells)
  for (int64_t q = 0; q < n; ++q) f(owned_[size_t(q)]);
}

template <class F>
JacobiResidual SlabFluid::max_over_owned(F&& f) const {
  const int64_t n = int64_t(owned_.size());
  JacobiResidual r{};
#pragma omp parallel for schedule(static) reduction(jmax : r) if (owned_.size() >= kFluidParallelCells)
  for (int64_t q = 0; q < n; ++q) r = jacobi_residual_combine(r, f(owned_[size_t(q)]));
  return r;
}

void SlabFluid::exchange(std::initializer_list<std::vector<Real>*> fields, Ghosts which) {
  if (ranks_ == 1) return;
  const size_t elem = fields.size() * sizeof(Real);
  const uint32_t layer = uint32_t(grid_.nx) * uint32_t(grid_.ny);
  std::vector<std::vector<unsigned char>> out(static_cast<size_t>(ranks_));
  for (int q = 0; q < ranks_; ++q) {
    std::vector<unsigned char>& o = out[size_t(q)];
    o.reserve(give_[which][size_t(q)].size() * size_t(grid_.nz) * elem);
    for (uint32_t column : give_[which][size_t(q)])
      for (int32_t k = 0; k < grid_.nz; ++k) {
        const uint32_t c = column + uint32_t(k) * layer;
        for (const std::vector<Real>* a : fields) {
          const size_t at = o.size();
          o.resize(at + sizeof(Real));
          std::memcpy(o.data() + at, &(*a)[c], sizeof(Real));
        }
      }
  }
  const std::vector<unsigned char> in = mpi::exchange_known(comm_, out, elem, take_cells_[which]);
  const unsigned char* at = in.data();
  for (int q = 0; q < ranks_; ++q)
    for (uint32_t column : take_[which][size_t(q)])
      for (int32_t k = 0; k < grid_.nz; ++k) {
        const uint32_t c = column + uint32_t(k) * layer;
        for (std::vector<Real>* a : fields) {
          std::memcpy(&(*a)[c], at, sizeof(Real));
          at += sizeof(Real);
        }
      }
  if (at != in.data() + in.size()) throw std::logic_error("fluid ghost exchange: unexpected byte count");
}

void SlabFluid::set_top_layers(const TopWall& top, Real t) {
  const int32_t k_top = fluid_top_layer(grid_, top);
  const Real pt = fluid_p_top(fp_, t);
  for (size_t c = size_t(k_top) * size_t(grid_.nx) * size_t(grid_.ny); c < c_.p.size(); ++c) c_.p[c] = pt;
}

void SlabFluid::grain_to_grid(const GrainView& v, const CellGrid& cg, Real dt, bool first) {
  const FluidView f = view();
  const Real dt_f = Real(fp_.n_dem) * dt;
  const int32_t fst = first ? 1 : 0;
  const int64_t n = int64_t(owned_.size());
  // Each cell gathers the grains of its contact cells: parallel even on small grids.
#pragma omp parallel for schedule(dynamic, 16)
  for (int64_t q = 0; q < n; ++q) fluid_cell_porosity(owned_[size_t(q)], v, cg, grid_, fp_, f, dt_f, fst);
  exchange({&c_.phi, &c_.k});  // the source's porosity gradient and the rows' face permeabilities
}

namespace {

// The max over every rank of each rank's residual, combined in rank order as one rank combines
// its cells (a max: the order changes no bit; a NaN on any rank stays).
JacobiResidual residual_over_ranks(MPI_Comm comm, JacobiResidual mine) {
  std::vector<unsigned char> bytes(sizeof mine);
  std::memcpy(bytes.data(), &mine, sizeof mine);
  uint32_t unused = 0;
  const std::vector<unsigned char> all = mpi::all_gather(comm, bytes, &unused);
  JacobiResidual r{};
  for (size_t at = 0; at + sizeof mine <= all.size(); at += sizeof mine) {
    JacobiResidual q;
    std::memcpy(&q, all.data() + at, sizeof q);
    r = jacobi_residual_combine(r, q);
  }
  return r;
}

}  // namespace

// CpuBackend::fluid_solve over the owned cells, with the ghost columns exchanged after the rows
// and after every sweep, and the two max-reductions over the ranks.
void SlabFluid::solve(const TopWall& top, Real t, Real dt, int64_t step) {
  const Real dt_f = Real(fp_.n_dem) * dt;
  const DrainedFace face = fluid_drained_face(grid_, top);
  const int32_t k_top = face.layer;
  const Real pt = fluid_p_top(fp_, t);
  const JacobiSchedule sched = JacobiSchedule::of(fp_);
  Real rho2 = 0, omega = JacobiSchedule::first_omega();
  {
    const FluidView f = view();
    const JacobiResidual rho = max_over_owned([&](uint32_t c) {
      return JacobiResidual{darcy_prepare_cell(c, grid_, fp_, f, dt_f, face, pt), 0};
    });
    rho2 = JacobiSchedule::chebyshev_rho2(residual_over_ranks(comm_, rho));
  }
  // A sweep of an edge cell reads the lower neighbours' upper faces along x and y and the face
  // neighbours' pressures (the Dirichlet layers now at p_top(t)).
  exchange({&c_.face_x, &c_.face_y, &c_.p});
  bool converged = false;
  Real residual = 0;
  int32_t it = 0;
  while (it < sched.max_iter) {
    ++it;
    const bool check = sched.is_check(it);
    const FluidView f = view();
    // p_next holds the iterate before last (Chebyshev reads it at its own cell only).
    auto update = [&](uint32_t c) {
      return sched.update(darcy_jacobi_update(c, grid_, f, k_top, pt), f.p_next[c], omega, it);
    };
    JacobiResidual res{};
    if (check)
      res = max_over_owned([&](uint32_t c) {
        const Real pn = update(c);
        f.p_next[c] = pn;
        return jacobi_cell_residual(pn, f.p[c]);
      });
    else
      for_owned([&](uint32_t c) { f.p_next[c] = update(c); });
    omega = sched.next_omega(it, rho2, omega);
    c_.p.swap(c_.p_next);
    exchange({&c_.p});
    if (check) {
      residual = jacobi_scaled_residual(residual_over_ranks(comm_, res));
      if (sched.converged(residual)) {
        converged = true;
        break;
      }
    }
  }
  mpi::collectively(comm_, [&] { log_.record(converged, it, residual, step, fp_); });
  gradients();
}

void SlabFluid::gradients() {
  const FluidView f = view();
  for_owned([&](uint32_t c) { fluid_cell_gradient(c, grid_, f); });
  // A grain near a brick face reads the cells beyond it; near a corner, the diagonal column's.
  exchange({&c_.gx, &c_.gy, &c_.gz}, kFacesAndCorners);
}

void SlabFluid::forces(const GrainView& v, const Vec3& gravity, SlotMask m, std::vector<Real>& fx,
                       std::vector<Real>& fy, std::vector<Real>& fz) {
  const FluidView f = view();
  fx.resize(v.n), fy.resize(v.n), fz.resize(v.n);
#pragma omp parallel for schedule(static)
  for (int64_t s = 0; s < int64_t(v.n); ++s) {
    if (!m.has(uint32_t(s))) continue;
    const Vec3 ff = grain_fluid_force(uint32_t(s), v, grid_, fp_, f, gravity);
    fx[size_t(s)] = ff.x, fy[size_t(s)] = ff.y, fz[size_t(s)] = ff.z;
    v.fx[s] += ff.x;
    v.fy[s] += ff.y;
    v.fz[s] += ff.z;
  }
}

void SlabFluid::whole(FluidState& out) const {
  const std::vector<const std::vector<Real>*> fields = {&c_.p, &c_.phi, &c_.dphi_dt, &c_.k, &c_.vx, &c_.vy, &c_.vz};
  const size_t elem = fields.size() * sizeof(Real);
  std::vector<unsigned char> mine;
  mine.reserve(owned_.size() * elem);
  for_brick_cells(layout_, grid_, rank_, [&](uint32_t c) {
    for (const std::vector<Real>* a : fields) {
      const size_t at = mine.size();
      mine.resize(at + sizeof(Real));
      std::memcpy(mine.data() + at, &(*a)[c], sizeof(Real));
    }
  });
  uint32_t unused = 0;
  const std::vector<unsigned char> all = mpi::all_gather(comm_, mine, &unused);
  const size_t nc = grid_.n_cells();
  std::vector<Real>* dst[] = {&out.p, &out.phi, &out.dphi_dt, &out.k, &out.vx, &out.vy, &out.vz};
  for (std::vector<Real>* a : dst) a->assign(nc, 0);
  const unsigned char* at = all.data();
  for (int q = 0; q < ranks_; ++q)  // the ranks' bricks in rank order, each as it packed them
    for_brick_cells(layout_, grid_, q, [&](uint32_t c) {
      for (std::vector<Real>* a : dst) {
        std::memcpy(&(*a)[c], at, sizeof(Real));
        at += sizeof(Real);
      }
    });
  if (at != all.data() + all.size()) throw std::logic_error("fluid cells gather: unexpected byte count");
  out.unconverged = log_.unconverged_run;
}

}  // namespace tillsim
