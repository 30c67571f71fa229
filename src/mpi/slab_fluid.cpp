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

// Column i wrapped onto the grid of n columns (periodic), or -1 beyond a bounded end.
int32_t column_or_none(int32_t i, int32_t n, bool periodic) {
  if (i >= 0 && i < n) return i;
  if (!periodic) return -1;
  return (i + n) % n;
}

// The rank whose columns [first[q], first[q + 1]) hold column i.
int column_owner(const std::vector<int32_t>& first, int32_t i) {
  int q = 0;
  while (first[size_t(q) + 1] <= i) ++q;
  return q;
}

// The ghost columns of rank q: the column below its first and the one above its last.
std::vector<int32_t> ghost_columns(const std::vector<int32_t>& first, int q, bool periodic) {
  const int32_t n = first.back();
  std::vector<int32_t> out;
  for (int32_t i :
       {column_or_none(first[size_t(q)] - 1, n, periodic), column_or_none(first[size_t(q) + 1], n, periodic)})
    if (i >= 0 && column_owner(first, i) != q && (out.empty() || out[0] != i)) out.push_back(i);
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace

void SlabFluid::begin(MPI_Comm comm, const SimParams& p, const SlabLayout& layout, FluidArrays staged,
                      int32_t unconverged, Real round_off_floor) {
  comm_ = comm;
  rank_ = mpi::rank_of(comm);
  ranks_ = mpi::size_of(comm);
  grid_ = make_fluid_grid(p);
  fp_ = p.fluid;
  first_.resize(size_t(ranks_) + 1);
  for (int q = 0; q <= ranks_; ++q) first_[size_t(q)] = layout.first_cell(q);
  lo_ = first_[size_t(rank_)], hi_ = first_[size_t(rank_) + 1];
  // What each rank needs of this one, and this one of each rank.
  const bool periodic = grid_.periodic_x != 0;
  give_.assign(size_t(ranks_), {});
  take_.assign(size_t(ranks_), {});
  take_cells_.assign(size_t(ranks_), 0);
  const int cells_per_column = grid_.ny * grid_.nz;
  for (int q = 0; q < ranks_; ++q)
    for (int32_t i : ghost_columns(first_, q, periodic)) {
      const int owner = column_owner(first_, i);
      if (owner == rank_) give_[size_t(q)].push_back(i);
      if (q == rank_) take_[size_t(owner)].push_back(i);
    }
  for (int q = 0; q < ranks_; ++q) take_cells_[size_t(q)] = int(take_[size_t(q)].size()) * cells_per_column;
  owned_.clear();
  for (int32_t k = 0; k < grid_.nz; ++k)
    for (int32_t j = 0; j < grid_.ny; ++j)
      for (int32_t i = lo_; i < hi_; ++i) owned_.push_back(fluid_index(i, j, k, grid_));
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

void SlabFluid::exchange(std::initializer_list<std::vector<Real>*> fields) {
  if (ranks_ == 1) return;
  const size_t elem = fields.size() * sizeof(Real);
  std::vector<std::vector<unsigned char>> out(static_cast<size_t>(ranks_));
  for (int q = 0; q < ranks_; ++q) {
    std::vector<unsigned char>& o = out[size_t(q)];
    o.reserve(give_[size_t(q)].size() * size_t(grid_.ny * grid_.nz) * elem);
    for (int32_t i : give_[size_t(q)])
      for (int32_t k = 0; k < grid_.nz; ++k)
        for (int32_t j = 0; j < grid_.ny; ++j) {
          const uint32_t c = fluid_index(i, j, k, grid_);
          for (const std::vector<Real>* a : fields) {
            const size_t at = o.size();
            o.resize(at + sizeof(Real));
            std::memcpy(o.data() + at, &(*a)[c], sizeof(Real));
          }
        }
  }
  const std::vector<unsigned char> in = mpi::exchange_known(comm_, out, elem, take_cells_);
  const unsigned char* at = in.data();
  for (int q = 0; q < ranks_; ++q)
    for (int32_t i : take_[size_t(q)])
      for (int32_t k = 0; k < grid_.nz; ++k)
        for (int32_t j = 0; j < grid_.ny; ++j) {
          const uint32_t c = fluid_index(i, j, k, grid_);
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
  // A sweep of an edge cell reads the lower neighbour's upper face and both neighbours' pressures
  // (the Dirichlet layers now at p_top(t)).
  exchange({&c_.face_x, &c_.p});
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
  exchange({&c_.gx, &c_.gy, &c_.gz});  // a grain near a slab face reads the cell beyond it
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
  mine.reserve(size_t(hi_ - lo_) * size_t(grid_.ny * grid_.nz) * elem);
  auto cells_of = [&](int32_t a, int32_t b, auto&& f) {
    for (int32_t i = a; i < b; ++i)
      for (int32_t k = 0; k < grid_.nz; ++k)
        for (int32_t j = 0; j < grid_.ny; ++j) f(fluid_index(i, j, k, grid_));
  };
  cells_of(lo_, hi_, [&](uint32_t c) {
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
  cells_of(0, grid_.nx, [&](uint32_t c) {  // the ranks' columns in rank order: ascending
    for (std::vector<Real>* a : dst) {
      std::memcpy(&(*a)[c], at, sizeof(Real));
      at += sizeof(Real);
    }
  });
  out.unconverged = log_.unconverged_run;
}

}  // namespace tillsim
