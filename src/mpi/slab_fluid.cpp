#include "mpi/slab_fluid.h"

#include <algorithm>
#include <cstring>
#include <stdexcept>
#include <string>
#include <utility>

#include "mpi/comm.h"
#include "mpi/shared_state.h"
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
  const BrickColumns b = columns_of(layout_, rank_);
  win_ = FluidWindow(grid_, layout_.x().parts(), layout_.y().parts(), b.i0, b.i1, b.j0, b.j1);
  // What each rank needs of this one, and this one of each rank, for both kinds of exchange: the
  // columns of today's all-to-all, now to and from the neighbours that have any.
  const uint32_t nx = uint32_t(grid_.nx);
  const FluidGrid& lg = win_.grid();
  // Every local column by its global index (a column held twice comes twice).
  std::vector<std::pair<uint32_t, uint32_t>> by_global;
  for (int32_t lj = 0; lj < lg.ny; ++lj)
    for (int32_t li = 0; li < lg.nx; ++li)
      by_global.emplace_back(uint32_t(win_.x().global[size_t(li)]) + nx * uint32_t(win_.y().global[size_t(lj)]),
                             uint32_t(li) + uint32_t(lg.nx) * uint32_t(lj));
  std::sort(by_global.begin(), by_global.end());
  for (int w : {kFaces, kFacesAndCorners}) {
    Peers& pe = peers_[w];
    pe = Peers{};
    const std::vector<uint32_t> mine = ghost_columns(layout_, grid_, rank_, w == kFacesAndCorners);
    for (int q = 0; q < ranks_; ++q) {
      if (q == rank_) continue;
      std::vector<uint32_t> give, take;
      for (uint32_t c : ghost_columns(layout_, grid_, q, w == kFacesAndCorners))
        if (column_owner(layout_, int32_t(c % nx), int32_t(c / nx)) == rank_)
          give.push_back(uint32_t(win_.column(int32_t(c % nx), int32_t(c / nx))));
      for (uint32_t c : mine)
        if (column_owner(layout_, int32_t(c % nx), int32_t(c / nx)) == q) take.push_back(c);
      if (!give.empty()) pe.to.push_back(q), pe.give.push_back(std::move(give));
      if (take.empty()) continue;
      std::vector<std::pair<uint32_t, uint32_t>> fills;  // (place in the message, local column)
      for (size_t r = 0; r < take.size(); ++r) {
        auto it = std::lower_bound(by_global.begin(), by_global.end(), std::make_pair(take[r], uint32_t(0)));
        for (; it != by_global.end() && it->first == take[r]; ++it) fills.emplace_back(uint32_t(r), it->second);
      }
      pe.from.push_back(q), pe.take.push_back(std::move(fills)), pe.take_columns.push_back(take.size());
    }
  }
  owned_.clear(), owned_global_.clear();
  for (int32_t k = 0; k < grid_.nz; ++k)
    for (int32_t j = b.j0; j < b.j1; ++j)
      for (int32_t i = b.i0; i < b.i1; ++i) {
        owned_.push_back(win_.cell(i, j, k));
        owned_global_.push_back(fluid_index(i, j, k, grid_));
      }
  // The staged arrays, one at a time from rank 0, each cut to the window (ghost columns too: the
  // first stencils after an upload read them before any exchange).
  const uint32_t held = win_.n_cells();
  auto cut = [&](std::vector<Real>& whole) {
    mpi::broadcast_elements(comm_, whole);
    std::vector<Real> mine(held);
    for (uint32_t c = 0; c < held; ++c) mine[c] = whole[win_.global_cell(c, grid_)];
    std::vector<Real>().swap(whole);
    return mine;
  };
  FluidArrays local;
  local.p = cut(staged.p), local.phi = cut(staged.phi), local.dphi_dt = cut(staged.dphi_dt);
  local.k = cut(staged.k), local.vx = cut(staged.vx), local.vy = cut(staged.vy), local.vz = cut(staged.vz);
  c_.take(std::move(local), held);
  log_.reset(unconverged, round_off_floor);
}

uint64_t SlabFluid::neighbours() const {
  std::vector<int> q = peers_[kFacesAndCorners].to;  // (the faces' are among them)
  q.insert(q.end(), peers_[kFacesAndCorners].from.begin(), peers_[kFacesAndCorners].from.end());
  std::sort(q.begin(), q.end());
  return uint64_t(std::unique(q.begin(), q.end()) - q.begin());
}

FluidView SlabFluid::view() { return c_.view(win_.n_cells()); }

HostCells SlabFluid::owned_cells_loop() const { return HostCells{uint32_t(owned_.size()), owned_.data()}; }

void SlabFluid::exchange(std::initializer_list<std::vector<Real>*> fields, Ghosts which) {
  const Peers& pe = peers_[which];
  const size_t elem = fields.size() * sizeof(Real);
  const size_t nz = size_t(grid_.nz);
  const uint32_t layer = uint32_t(win_.grid().nx) * uint32_t(win_.grid().ny);
  std::vector<std::vector<unsigned char>> out(pe.to.size());
  for (size_t i = 0; i < pe.to.size(); ++i) {  // each column bottom to top, the fields of each cell
    std::vector<unsigned char>& o = out[i];
    o.resize(pe.give[i].size() * nz * elem);
    unsigned char* at = o.data();
    for (uint32_t column : pe.give[i])
      for (size_t k = 0; k < nz; ++k)
        for (const std::vector<Real>* a : fields) {
          std::memcpy(at, &(*a)[column + uint32_t(k) * layer], sizeof(Real));
          at += sizeof(Real);
        }
  }
  std::vector<size_t> bytes(pe.from.size());
  for (size_t i = 0; i < pe.from.size(); ++i) bytes[i] = pe.take_columns[i] * nz * elem;
  const std::vector<std::vector<unsigned char>> in = mpi::exchange_with(comm_, pe.to, out, pe.from, bytes);
  for (size_t i = 0; i < pe.from.size(); ++i)
    for (const auto& [r, column] : pe.take[i]) {
      const unsigned char* at = in[i].data() + size_t(r) * nz * elem;
      for (size_t k = 0; k < nz; ++k)
        for (std::vector<Real>* a : fields) {
          std::memcpy(&(*a)[column + uint32_t(k) * layer], at, sizeof(Real));
          at += sizeof(Real);
        }
    }
}

void SlabFluid::set_top_layers(const TopWall& top, double t) {
  const int32_t k_top = fluid_top_layer(grid_, top);
  const Real pt = fluid_p_top(fp_, t);
  const FluidGrid& lg = win_.grid();
  for (size_t c = size_t(k_top) * size_t(lg.nx) * size_t(lg.ny); c < c_.p.size(); ++c) c_.p[c] = pt;
}

void SlabFluid::grain_to_grid(const GrainView& v, const CellGrid& cg, Real dt, bool first) {
  const FluidView f = view();
  const Real dt_f = Real(fp_.n_dem) * dt;
  const int32_t fst = first ? 1 : 0;
  const int64_t n = int64_t(owned_.size());
  // Each cell gathers the grains of its contact cells: parallel even on small grids. The lanes of
  // fluid_cell_porosity, in its order, placed by the whole grid; the result into the window.
#pragma omp parallel for schedule(dynamic, 16)
  for (int64_t q = 0; q < n; ++q) {
    PorosityPart sum;
    for (int32_t lane = 0; lane < kPorosityLanes; ++lane)
      sum = porosity_part_add(sum, fluid_cell_porosity_part(owned_global_[size_t(q)], lane, v, cg, grid_));
    fluid_cell_porosity_store(owned_[size_t(q)], sum, win_.grid(), fp_, f, dt_f, fst);
  }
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
void SlabFluid::solve(const TopWall& top, double t, Real dt, int64_t step) {
  const Real dt_f = Real(fp_.n_dem) * dt;
  const DrainedFace face = fluid_drained_face(grid_, top);
  const int32_t k_top = face.layer;
  const Real pt = fluid_p_top(fp_, t);
  const JacobiSchedule sched = JacobiSchedule::of(fp_);
  Real rho2 = 0;
  {
    const FluidView f = view();
    const JacobiResidual rho = owned_cells_loop().max_over([&](uint32_t c) {
      return JacobiResidual{darcy_prepare_cell(c, win_.grid(), fp_, f, dt_f, face, pt), 0};
    });
    rho2 = JacobiSchedule::chebyshev_rho2(residual_over_ranks(comm_, rho));
  }
  // A sweep of an edge cell reads the lower neighbours' upper faces along x and y and the face
  // neighbours' pressures (the Dirichlet layers now at p_top(t)).
  exchange({&c_.face_x, &c_.face_y, &c_.p});
  const JacobiOutcome out = host_jacobi_sweeps(
      sched, rho2, win_.grid(), k_top, pt, owned_cells_loop(), c_, win_.n_cells(),
      [&](JacobiResidual r) { return residual_over_ranks(comm_, r); }, [&] { exchange({&c_.p}); });
  mpi::collectively(comm_, [&] { log_.record(out.converged, out.sweeps, out.residual, step, fp_); });
  gradients();
}

void SlabFluid::gradients() {
  const FluidView f = view();
  owned_cells_loop().for_each([&](uint32_t c) { fluid_cell_gradient(c, win_.grid(), f); });
  // A grain near a brick face reads the cells beyond it; near a corner, the diagonal column's.
  exchange({&c_.gx, &c_.gy, &c_.gz}, kFacesAndCorners);
}

namespace {

// The cells of the window (a rank's part of the grid) by their (i, j, k) on the whole grid:
// negative for a column the window does not hold.
struct WindowCells {
  const FluidWindow* win;
  int64_t operator()(int32_t i, int32_t j, int32_t k) const {
    const int64_t column = win->column(i, j);
    if (column < 0) return -1;
    return column + int64_t(k) * int64_t(win->grid().nx) * int64_t(win->grid().ny);
  }
};

}  // namespace

void SlabFluid::forces(const GrainView& v, const Vec3& gravity, SlotMask m, std::vector<Real>& fx,
                       std::vector<Real>& fy, std::vector<Real>& fz) {
  const FluidView f = view();
  fx.resize(v.n), fy.resize(v.n), fz.resize(v.n);
  int64_t outside = 0;
#pragma omp parallel for schedule(static) reduction(+ : outside)
  for (int64_t s = 0; s < int64_t(v.n); ++s) {
    if (!m.has(uint32_t(s))) continue;
    Vec3 ff{0, 0, 0};
    if (!grain_fluid_force_in(uint32_t(s), v, grid_, fp_, f, gravity, WindowCells{&win_}, &ff)) {
      ++outside;
      continue;
    }
    fx[size_t(s)] = ff.x, fy[size_t(s)] = ff.y, fz[size_t(s)] = ff.z;
    v.fx[s] += ff.x;
    v.fy[s] += ff.y;
    v.fz[s] += ff.z;
  }
  // The skin keeps every owned grain within half a cell of its brick (docs/parallel.md).
  if (outside > 0) throw std::logic_error("fluid force: a grain beyond its rank's ghost columns");
}

void SlabFluid::whole(FluidState& out) const {
  const std::vector<const std::vector<Real>*> fields = {&c_.p, &c_.phi, &c_.dphi_dt, &c_.k, &c_.vx, &c_.vy, &c_.vz};
  const size_t elem = fields.size() * sizeof(Real);
  std::vector<unsigned char> mine;
  mine.reserve(owned_.size() * elem);
  for_brick_cells(layout_, grid_, rank_, [&](uint32_t c) {
    int32_t i, j, k;
    fluid_ijk(c, grid_, i, j, k);
    const uint32_t lc = win_.cell(i, j, k);
    for (const std::vector<Real>* a : fields) {
      const size_t at = mine.size();
      mine.resize(at + sizeof(Real));
      std::memcpy(mine.data() + at, &(*a)[lc], sizeof(Real));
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
