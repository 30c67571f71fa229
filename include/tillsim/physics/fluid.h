// The Darcy pore-pressure stage (seed eq. 5) as host+device functions of values, called per fluid
// cell or per grain by both backends (CPU loops, CUDA kernels 1:1). No atomics: the grain -> grid
// step is a per-cell gather over the contact-cell list, the grid -> grain step a per-grain gather
// over 8 cells, and the Jacobi sweep reads one array and writes another.
//
// Grid: nx x ny x nz cells covering the domain box, cell-centred values, cell (i, j, k) at index
// (k ny + j) nx + i, centre origin + (i + 1/2, j + 1/2, k + 1/2) h.
// Equation (seed eq. 5 multiplied by beta_f phi eta; docs/physics.md "Pore pressure"), for the excess
// pressure p with p_total = p + G.(x - origin):
//   beta_f phi eta dp/dt = div(k grad p_total) - eta/(1-phi) (dphi/dt + vbar.grad phi)
// (G constant, so dp_total/dt = dp/dt; div(k G) is non-zero where k varies along G.)
// Backward Euler over the fluid step dt_f = n_dem dt, faces with the harmonic mean of the two
// cells' k, assembled once per fluid step (darcy_prepare_cell) and solved by Jacobi sweeps
// (darcy_jacobi_update), optionally Chebyshev-accelerated, on the schedule of
// physics/jacobi_schedule.h.
#pragma once
#include "tillsim/physics/cell_grid.h"
#include "tillsim/physics/clock.h"
#include "tillsim/physics/grain_view.h"
#include "tillsim/physics/jacobi_schedule.h"

namespace tillsim {

struct FluidGrid {
  int32_t nx = 0, ny = 0, nz = 0;
  Vec3 origin{0, 0, 0};
  Vec3 h{1, 1, 1};       // cell size, m
  Vec3 inv_h{1, 1, 1};   // 1/h, 1/m
  Vec3 length{1, 1, 1};  // domain lengths (minimum image), m
  int32_t periodic_x = 0, periodic_y = 0;
  TILLSIM_HD uint32_t n_cells() const { return uint32_t(nx) * uint32_t(ny) * uint32_t(nz); }
};

// The fluid grid of a parameter set (no checks: validate_state refuses unusable grids).
TILLSIM_HD inline FluidGrid make_fluid_grid(const SimParams& p) {
  FluidGrid g;
  g.nx = p.fluid.nx, g.ny = p.fluid.ny, g.nz = p.fluid.nz;
  g.origin = p.domain.origin;
  g.length = p.domain.length;
  g.h = {p.domain.length.x / Real(g.nx), p.domain.length.y / Real(g.ny), p.domain.length.z / Real(g.nz)};
  g.inv_h = {Real(g.nx) / p.domain.length.x, Real(g.ny) / p.domain.length.y, Real(g.nz) / p.domain.length.z};
  g.periodic_x = p.domain.periodic_x, g.periodic_y = p.domain.periodic_y;
  return g;
}

// Pointers to the per-cell arrays of a backend (host or device), n_cells entries each.
struct FluidView {
  uint32_t n_cells = 0;
  Real* p;             // excess pressure: current Jacobi iterate, and the result of a fluid step, Pa
  Real* p_next;        // Jacobi target (the backend swaps p and p_next after each sweep)
  Real* p_old;         // pressure at the start of the fluid step (time level n), Pa
  Real* phi;           // porosity of the last grain -> grid step
  Real* dphi_dt;       // 1/s
  Real* k;             // permeability, m^2
  Real *vx, *vy, *vz;  // mean grain velocity, m/s
  Real* src;           // eta/(1-phi) (dphi/dt + vbar.grad phi), Pa (fluid_cell_source)
  Real *gx, *gy, *gz;  // grad p (excess) at cell centres, Pa/m (fluid_cell_gradient)
  // The row of each cell for this fluid step's sweeps (darcy_prepare_cell), scaled so that every
  // term of diag p = b + sum_f face_f p_f is a pressure (Pa):
  Real *face_x, *face_y, *face_z;  // coefficient k_f/h^2 of the cell's upper face along x, y, z, -
  Real* b;                         // right-hand side without the neighbours' pressures, Pa
  Real* inv_diag;                  // 1 / diagonal, -
};

TILLSIM_HD inline uint32_t fluid_index(int32_t i, int32_t j, int32_t k, const FluidGrid& g) {
  return (uint32_t(k) * uint32_t(g.ny) + uint32_t(j)) * uint32_t(g.nx) + uint32_t(i);
}

TILLSIM_HD inline void fluid_ijk(uint32_t c, const FluidGrid& g, int32_t& i, int32_t& j, int32_t& k) {
  i = int32_t(c % uint32_t(g.nx));
  j = int32_t((c / uint32_t(g.nx)) % uint32_t(g.ny));
  k = int32_t(c / (uint32_t(g.nx) * uint32_t(g.ny)));
}

TILLSIM_HD inline Vec3 fluid_centre(int32_t i, int32_t j, int32_t k, const FluidGrid& g) {
  return {g.origin.x + (Real(i) + Real(0.5)) * g.h.x, g.origin.y + (Real(j) + Real(0.5)) * g.h.y,
          g.origin.z + (Real(k) + Real(0.5)) * g.h.z};
}

TILLSIM_HD inline Real fluid_centre_z(int32_t k, const FluidGrid& g) {
  return g.origin.z + (Real(k) + Real(0.5)) * g.h.z;
}

// Kozeny-Carman: k = k_c phi^3 / (1 - phi)^2, m^2.
TILLSIM_HD inline Real kozeny_carman(Real phi, Real k_c) {
  const Real s = Real(1) - phi;
  return k_c * phi * phi * phi / (s * s);
}

TILLSIM_HD inline Real harmonic_mean(Real a, Real b) {
  const Real s = a + b;
  return s > Real(0) ? Real(2) * a * b / s : Real(0);
}

// Top Dirichlet pressure p_0 + A sin(2 pi f t) at time t (s, the double clock: clock.h), Pa.
TILLSIM_HD inline Real fluid_p_top(const FluidParams& f, double t) {
  return clock_sinusoid(f.p_top, f.p_top_amp, f.p_top_freq, t);
}

// The drained top face, where p = p_top(t). With a top wall it is the wall's plane z_w (the top
// of the granular column): the cell layers whose centre is at or above z_w are Dirichlet (p =
// p_top, out of the solve), and the layer below them, k_top - 1, has its upper face at z_w, `gap`
// above its centre (darcy_drained_face). Without a top wall, or with the wall above the top
// layer's centre, the top grid layer is Dirichlet and gap = h_z: the face at that layer's centre.
// The granular column, whose porosity gradient enters the source (fluid_cell_source), is every
// layer without a top wall, and the solved layers (below k_top) with one.
struct DrainedFace {
  int32_t layer;   // k_top: the first Dirichlet cell layer (0: every layer is Dirichlet)
  int32_t column;  // layers 0 .. column - 1 hold the granular column
  Real gap;        // z_w minus the centre of layer k_top - 1, m, in (0, h_z]
};
TILLSIM_HD inline DrainedFace fluid_drained_face(const FluidGrid& g, const TopWall& top) {
  DrainedFace d{g.nz - 1, g.nz, g.h.z};
  if (top.mode == int32_t(TopWallMode::kNone)) return d;
  const Real zw = Real(top.z);                              // (the grid's geometry is Real)
  int32_t k = cell_coord(zw, g.origin.z, g.inv_h.z, g.nz);  // the wall's cell
  if (fluid_centre_z(k, g) < zw) ++k;                       // its centre lies below the wall: solved
  if (k > g.nz - 1) k = g.nz - 1;
  d.layer = k, d.column = k;
  if (k > 0) {
    const Real gap = zw - fluid_centre_z(k - 1, g);
    d.gap = gap < g.h.z ? gap : g.h.z;
  }
  return d;
}

// First cell layer held at p_top (fluid_drained_face); layers at and above it are Dirichlet.
TILLSIM_HD inline int32_t fluid_top_layer(const FluidGrid& g, const TopWall& top) {
  return fluid_drained_face(g, top).layer;
}

// Coefficient (dimensionless, like a_f = k_f/h^2) of the drained face of a
// cell of layer k_top - 1, whose centre lies `gap` below the face: 1/(h R), R the integral of dz/k
// from the centre to the face, with the cell's own k_c up to its upper face and k_up (the Dirichlet
// cell above) beyond. gap <= h/2: k_c/(h gap), the half-cell face of a fixed-pressure side at
// gap = h/2; gap = h: the inner face's harmonic mean k_f/h^2 (a face at the Dirichlet cell's
// centre, the same bits as before the face was placed at the wall). Continuous in gap.
TILLSIM_HD inline Real darcy_drained_face(Real k_c, Real k_up, Real gap, Real h, Real inv_h2) {
  if (gap >= h) return harmonic_mean(k_c, k_up) * inv_h2;
  const Real half = Real(0.5) * h;
  if (gap <= half) return k_c / (h * gap);
  const Real den = h * (half * k_up + (gap - half) * k_c);
  return den > Real(0) ? k_c * k_up / den : Real(0);
}

// Trilinear ("hat") weight along one axis of a grain at u = (x - centre)/h cell widths from a
// cell centre. On the first/last cell of a non-periodic axis the hat is extended to a constant
// beyond the centre, so the weights of every grain sum to one.
TILLSIM_HD inline Real hat_weight(Real u, bool extend_lo, bool extend_hi) {
  if (u <= Real(0) && extend_lo) return Real(1);
  if (u >= Real(0) && extend_hi) return Real(1);
  const Real a = fabs(u);
  return a < Real(1) ? Real(1) - a : Real(0);
}

// Contact cells along one axis whose grains can have a weight in fluid cell `i`: those
// overlapping [centre - h, centre + h] (to the edge of the grid on an extended side).
struct CellRange {
  int32_t start, count;  // cells start .. start + count - 1, wrapped on a periodic axis
};
TILLSIM_HD inline CellRange contact_cell_range(int32_t i, int32_t n_fluid, Real centre, Real h, Real origin,
                                               Real inv_cell, int32_t n_cells, int32_t periodic) {
  if (periodic) {
    const int32_t lo = int32_t(floor((centre - h - origin) * inv_cell));
    const int32_t hi = int32_t(floor((centre + h - origin) * inv_cell));
    int32_t count = hi - lo + 1;
    if (count > n_cells) count = n_cells;
    return {lo, count};
  }
  const int32_t lo = i == 0 ? 0 : cell_coord(centre - h, origin, inv_cell, n_cells);
  const int32_t hi = i == n_fluid - 1 ? n_cells - 1 : cell_coord(centre + h, origin, inv_cell, n_cells);
  return {lo, hi - lo + 1};
}

TILLSIM_HD inline int32_t wrap_index(int32_t i, int32_t n) {
  i %= n;
  return i < 0 ? i + n : i;
}

// Grain -> grid for fluid cell c: a gather over the grains of the nearby contact cells, split into
// kPorosityLanes parts so that a GPU can give one fluid cell a warp (the grid has few cells, each
// with ~100 contact cells to visit). Part `lane` sums the rows (z, y) of contact cells lane,
// lane + kPorosityLanes, ...; each row's cells along x and their grains in cell-list order. The
// parts are added in lane order (fluid_cell_porosity on the CPU, a fixed shuffle sequence on the
// GPU), so both backends get the same bits.
constexpr int32_t kPorosityLanes = 32;
struct PorosityPart {
  Real vs = 0;       // solid volume, trilinear weights, m^3
  Vec3 mv{0, 0, 0};  // volume-weighted grain velocity sum, m^4/s
};
TILLSIM_HD inline PorosityPart porosity_part_add(PorosityPart a, const PorosityPart& b) {
  a.vs += b.vs;
  a.mv += b.mv;
  return a;
}
TILLSIM_HD inline PorosityPart fluid_cell_porosity_part(uint32_t c, int32_t lane, const GrainView& g,
                                                        const CellGrid& cg, const FluidGrid& fg) {
  int32_t i, j, k;
  fluid_ijk(c, fg, i, j, k);
  const Vec3 ctr = fluid_centre(i, j, k, fg);
  const CellRange rx = contact_cell_range(i, fg.nx, ctr.x, fg.h.x, cg.origin.x, cg.inv_size.x, cg.nx, cg.periodic_x);
  const CellRange ry = contact_cell_range(j, fg.ny, ctr.y, fg.h.y, cg.origin.y, cg.inv_size.y, cg.ny, cg.periodic_y);
  const CellRange rz = contact_cell_range(k, fg.nz, ctr.z, fg.h.z, cg.origin.z, cg.inv_size.z, cg.nz, 0);
  const bool lo_x = !fg.periodic_x && i == 0, hi_x = !fg.periodic_x && i == fg.nx - 1;
  const bool lo_y = !fg.periodic_y && j == 0, hi_y = !fg.periodic_y && j == fg.ny - 1;
  const bool lo_z = k == 0, hi_z = k == fg.nz - 1;
  PorosityPart part;
  const int32_t rows = rz.count * ry.count;
  for (int32_t q = lane; q < rows; q += kPorosityLanes) {
    const int32_t iz = rz.start + q / ry.count;
    const int32_t iy = cg.periodic_y ? wrap_index(ry.start + q % ry.count, cg.ny) : ry.start + q % ry.count;
    for (int32_t e = 0; e < rx.count; ++e) {
      const int32_t ix = cg.periodic_x ? wrap_index(rx.start + e, cg.nx) : rx.start + e;
      const uint32_t cell = cell_index(ix, iy, iz, cg);
      const uint32_t end = g.cell_end[cell];
      for (uint32_t t = g.cell_start[cell]; t < end; ++t) {
        const Real ux = min_image(g.x[t] - ctr.x, fg.length.x, fg.periodic_x) * fg.inv_h.x;
        const Real uy = min_image(g.y[t] - ctr.y, fg.length.y, fg.periodic_y) * fg.inv_h.y;
        const Real uz = (g.z[t] - ctr.z) * fg.inv_h.z;
        const Real w = hat_weight(ux, lo_x, hi_x) * hat_weight(uy, lo_y, hi_y) * hat_weight(uz, lo_z, hi_z);
        if (w == Real(0)) continue;
        const Real r = g.r[t];
        const Real wv = w * (Real(4) / Real(3) * kPi * r * r * r);
        part.vs += wv;
        part.mv += wv * Vec3{g.vx[t], g.vy[t], g.vz[t]};
      }
    }
  }
  return part;
}

// From the summed parts of cell c: porosity clamped to [phi_min, phi_max], dphi/dt from the
// porosity of the previous fluid step (0 when `first`), volume-weighted mean grain velocity,
// Kozeny-Carman permeability. Writes phi, dphi_dt, vx, vy, vz, k of cell c.
TILLSIM_HD inline void fluid_cell_porosity_store(uint32_t c, const PorosityPart& sum, const FluidGrid& fg,
                                                 const FluidParams& fp, const FluidView& f, Real dt_f, int32_t first) {
  const Real v_cell = fg.h.x * fg.h.y * fg.h.z;
  Real phi = Real(1) - sum.vs / v_cell;
  phi = phi < fp.phi_min ? fp.phi_min : (phi > fp.phi_max ? fp.phi_max : phi);
  f.dphi_dt[c] = first ? Real(0) : (phi - f.phi[c]) / dt_f;
  f.phi[c] = phi;
  f.k[c] = kozeny_carman(phi, fp.k_c);
  const Real inv = sum.vs > Real(0) ? Real(1) / sum.vs : Real(0);
  f.vx[c] = sum.mv.x * inv;
  f.vy[c] = sum.mv.y * inv;
  f.vz[c] = sum.mv.z * inv;
}

// The whole grain -> grid step of cell c on one thread (the CPU; the reference order).
TILLSIM_HD inline void fluid_cell_porosity(uint32_t c, const GrainView& g, const CellGrid& cg, const FluidGrid& fg,
                                           const FluidParams& fp, const FluidView& f, Real dt_f, int32_t first) {
  PorosityPart sum;
  for (int32_t lane = 0; lane < kPorosityLanes; ++lane)
    sum = porosity_part_add(sum, fluid_cell_porosity_part(c, lane, g, cg, fg));
  fluid_cell_porosity_store(c, sum, fg, fp, f, dt_f, first);
}

// Neighbour offsets (-1/0, 0/+1) and scale of a difference along one axis at index q: centred,
// one-sided at the edges of a non-periodic axis (n >= 3).
TILLSIM_HD inline Real axis_difference(const Real* a, uint32_t c, int32_t q, int32_t n, int32_t periodic, Real inv_h,
                                       uint32_t stride) {
  int32_t om = -1, op = 1;
  Real scale = Real(0.5) * inv_h;
  if (periodic) {
    if (q == 0) om = n - 1;
    if (q == n - 1) op = 1 - n;
  } else if (q == 0) {
    om = 0, scale = inv_h;
  } else if (q == n - 1) {
    op = 0, scale = inv_h;
  }
  const Real am = a[uint32_t(int64_t(c) + int64_t(om) * int64_t(stride))];
  const Real ap = a[uint32_t(int64_t(c) + int64_t(op) * int64_t(stride))];
  return (ap - am) * scale;
}

// Centred difference of a cell field at cell c = (i, j, k); one-sided at the edges of
// non-periodic axes (z always).
TILLSIM_HD inline Vec3 cell_gradient(const Real* a, uint32_t c, int32_t i, int32_t j, int32_t k, const FluidGrid& g) {
  const uint32_t sy = uint32_t(g.nx), sz = uint32_t(g.nx) * uint32_t(g.ny);
  return {axis_difference(a, c, i, g.nx, g.periodic_x, g.inv_h.x, 1),
          axis_difference(a, c, j, g.ny, g.periodic_y, g.inv_h.y, sy),
          axis_difference(a, c, k, g.nz, 0, g.inv_h.z, sz)};
}

// Source term of cell c, once per fluid step after the porosity of every cell is known:
// src = eta/(1-phi) (dphi/dt + vbar.grad phi), Pa. grad phi along z is taken within the granular
// column, layers 0 .. column - 1 (DrainedFace::column), one-sided on its last layer: a cell above
// the top wall holds no till, and its porosity (near 1) is no part of the column's gradient.
// Cells at and above `column` are out of the solve: src = 0.
TILLSIM_HD inline void fluid_cell_source(uint32_t c, const FluidGrid& g, const FluidParams& fp, const FluidView& f,
                                         int32_t column) {
  int32_t i, j, k;
  fluid_ijk(c, g, i, j, k);
  if (k >= column) {
    f.src[c] = Real(0);
    return;
  }
  const uint32_t sy = uint32_t(g.nx), sz = uint32_t(g.nx) * uint32_t(g.ny);
  const Vec3 gphi{axis_difference(f.phi, c, i, g.nx, g.periodic_x, g.inv_h.x, 1),
                  axis_difference(f.phi, c, j, g.ny, g.periodic_y, g.inv_h.y, sy),
                  column > 1 ? axis_difference(f.phi, c, k, column, 0, g.inv_h.z, sz) : Real(0)};
  const Real phi = f.phi[c];
  f.src[c] = fp.eta / (Real(1) - phi) * (f.dphi_dt[c] + dot(Vec3{f.vx[c], f.vy[c], f.vz[c]}, gphi));
}

// Neighbours of cell c along one axis (position `pos` of n cells, `stride` apart in the index):
// the lower and the upper one, wrapped on a periodic axis. Without a neighbour (the edge of a
// non-periodic axis) the index is still a cell of the grid, never read.
struct AxisNeighbours {
  uint32_t lo, hi;
  bool has_lo, has_hi;
};
TILLSIM_HD inline AxisNeighbours axis_neighbours(uint32_t c, int32_t pos, int32_t n, uint32_t stride,
                                                 int32_t periodic) {
  AxisNeighbours a;
  a.has_lo = pos > 0 || periodic;
  a.has_hi = pos < n - 1 || periodic;
  a.lo = pos > 0 ? c - stride : c + uint32_t(n - 1) * stride;
  a.hi = pos < n - 1 ? c + stride : c - uint32_t(n - 1) * stride;
  return a;
}

// The two faces of cell c along a lateral axis (x or y) in its row: cell size h, a_axis = 1/h^2,
// background gradient `grad` along it. Inner faces and periodic wraps: a_f = harmonic-mean k
// a_axis, and a_f G d (d = -h, +h: the background difference to the neighbour) goes into b; a
// fixed-pressure side: 2 k_c a_axis into diag and a_f (p_top + G d/2) into b; a no-flow side:
// nothing. Returns the upper face's coefficient (the one the cell stores; 0 without a neighbour).
TILLSIM_HD inline Real darcy_lateral_row(uint32_t c, int32_t pos, int32_t n, uint32_t stride, int32_t periodic,
                                         int32_t side_bc, Real h, Real a_axis, Real grad, const Real* k, Real p_top,
                                         Real& diag, Real& b) {
  const AxisNeighbours nb = axis_neighbours(c, pos, n, stride, periodic);
  const Real kc = k[c];
  const bool fixed = side_bc == int32_t(FluidSideBC::kFixedPressure);
  if (nb.has_lo) {
    const Real a = harmonic_mean(kc, k[nb.lo]) * a_axis;
    diag += a, b += a * (grad * (-h));
  } else if (fixed) {
    const Real a = Real(2) * kc * a_axis;
    diag += a, b += a * (p_top + grad * (Real(-0.5) * h));
  }
  Real a_hi = 0;
  if (nb.has_hi) {
    a_hi = harmonic_mean(kc, k[nb.hi]) * a_axis;
    diag += a_hi, b += a_hi * (grad * h);
  } else if (fixed) {
    const Real a = Real(2) * kc * a_axis;
    diag += a, b += a * (p_top + grad * (Real(0.5) * h));
  }
  return a_hi;
}

// Once per fluid step, for cell c, after the porosity of every cell is known: the source term
// (fluid_cell_source), p_old = p (time level n, also the warm start), and the row of the
// backward-Euler system
//   (C + sum_f a_f) p_c = C p_old_c - src_c + sum_f a_f v_f,   C = beta_f phi eta / dt_f,
// with a_f = k_f / h^2 (k_f the harmonic mean of the two cells' k) and v_f the neighbour's excess
// pressure plus the background difference G.(x_nb - x_c) (so that a_f (v_f - p_c) is the
// total-pressure difference). Bottom and no-flow sides: a_f = 0; fixed-pressure sides: a_f =
// 2 k_c/h^2 with the face value p_top(t) + G.(x_face - x_c); periodic axes wrap; the layer above
// always exists (k < k_top <= nz - 1), and on the last solved layer (k = k_top - 1) the upper
// face is the drained face, face.gap (m) above the centre (darcy_drained_face), its value p_top(t)
// held by the Dirichlet cell above. Stored for the sweeps (which then need no division and no
// permeability): face_x/face_y/face_z = the coefficient of the cell's upper face along each axis,
// b = C p_old - src + the boundary and background terms, inv_diag = 1/(C + sum_f a_f).
// Cells at and above layer k_top are Dirichlet: p = p_top, zero coefficients. Returns the row's
// Jacobi ratio sum_f a_f / (C + sum_f a_f) (0 for Dirichlet cells; a drained face counted at most
// as an inner face), the Chebyshev bound's term.
// Reads k and phi of the neighbours, writes only cell c.
TILLSIM_HD inline Real darcy_prepare_cell(uint32_t c, const FluidGrid& g, const FluidParams& fp, const FluidView& f,
                                          Real dt_f, const DrainedFace& face, Real p_top) {
  int32_t i, j, k;
  fluid_ijk(c, g, i, j, k);
  fluid_cell_source(c, g, fp, f, face.column);
  const int32_t k_top = face.layer;
  f.p_old[c] = f.p[c];
  if (k >= k_top) {
    f.p[c] = p_top;
    f.face_x[c] = f.face_y[c] = f.face_z[c] = Real(0);
    f.b[c] = p_top, f.inv_diag[c] = Real(0);
    return Real(0);
  }
  const Real C = fp.beta_f * f.phi[c] * fp.eta / dt_f;
  Real diag = C;
  Real b = C * f.p_old[c] - f.src[c];
  // 1/h^2 along each axis, 1/m^2
  const Real ihx2 = g.inv_h.x * g.inv_h.x, ihy2 = g.inv_h.y * g.inv_h.y, ihz2 = g.inv_h.z * g.inv_h.z;
  const uint32_t sy = uint32_t(g.nx), sz = uint32_t(g.nx) * uint32_t(g.ny);
  f.face_x[c] =
      darcy_lateral_row(c, i, g.nx, 1, g.periodic_x, fp.side_bc_x, g.h.x, ihx2, fp.grad_x, f.k, p_top, diag, b);
  f.face_y[c] =
      darcy_lateral_row(c, j, g.ny, sy, g.periodic_y, fp.side_bc_y, g.h.y, ihy2, fp.grad_y, f.k, p_top, diag, b);
  // z faces: no-flow bottom; the layer above always exists, Dirichlet (p_top) above the last
  // solved layer, whose face is the drained face.
  if (k > 0) diag += harmonic_mean(f.k[c], f.k[c - sz]) * ihz2;
  const Real a_in = harmonic_mean(f.k[c], f.k[c + sz]) * ihz2;
  const Real a_up = k + 1 == k_top ? darcy_drained_face(f.k[c], f.k[c + sz], face.gap, g.h.z, ihz2) : a_in;
  diag += a_up;
  f.face_z[c] = a_up;
  f.b[c] = b;
  f.inv_diag[c] = Real(1) / diag;
  // The Jacobi ratio counts a drained face at most as the inner face a_in it replaces: its
  // neighbour is fixed, so any part of it may be left out of the bound, and counting all of it
  // would take the bound to 1 as gap -> 0 (k_c/(h gap)), slowing Chebyshev ten-fold.
  if (a_up > a_in) return (diag - C - (a_up - a_in)) / diag;
  return (diag - C) / diag;
}

// One Jacobi update of cell c from the stored row (darcy_prepare_cell) and the neighbours'
// pressures in f.p: p_c = inv_diag (b + sum_f a_f p_f). A lower face's coefficient is the upper
// face of the neighbour below (harmonic_mean is symmetric, so it has the bits the row used).
// Cells at and above layer k_top are Dirichlet: p_top.
TILLSIM_HD inline Real darcy_jacobi_update(uint32_t c, const FluidGrid& g, const FluidView& f, int32_t k_top,
                                           Real p_top) {
  const uint32_t sy = uint32_t(g.nx), sz = uint32_t(g.nx) * uint32_t(g.ny);
  if (c >= uint32_t(k_top) * sz) return p_top;
  int32_t i, j, k;
  fluid_ijk(c, g, i, j, k);
  Real s = f.b[c];
  const AxisNeighbours x = axis_neighbours(c, i, g.nx, 1, g.periodic_x);
  if (x.has_lo) s += f.face_x[x.lo] * f.p[x.lo];
  if (x.has_hi) s += f.face_x[c] * f.p[x.hi];
  const AxisNeighbours y = axis_neighbours(c, j, g.ny, sy, g.periodic_y);
  if (y.has_lo) s += f.face_y[y.lo] * f.p[y.lo];
  if (y.has_hi) s += f.face_y[c] * f.p[y.hi];
  if (k > 0) s += f.face_z[c - sz] * f.p[c - sz];
  s += f.face_z[c] * f.p[c + sz];
  return s * f.inv_diag[c];
}

// grad p (excess) at the centre of cell c, after the solve: f.gx/gy/gz.
TILLSIM_HD inline void fluid_cell_gradient(uint32_t c, const FluidGrid& g, const FluidView& f) {
  int32_t i, j, k;
  fluid_ijk(c, g, i, j, k);
  const Vec3 gp = cell_gradient(f.p, c, i, j, k, g);
  f.gx[c] = gp.x, f.gy[c] = gp.y, f.gz[c] = gp.z;
}

// Interpolation stencil along one axis for a point at x: cells i0, i1 with weights 1-w, w (the
// transpose of hat_weight: the same weights the grain gives its volume to).
TILLSIM_HD inline void interp_axis(Real x, Real origin, Real inv_h, int32_t n, int32_t periodic, int32_t& i0,
                                   int32_t& i1, Real& w) {
  const Real u = (x - origin) * inv_h - Real(0.5);
  if (periodic) {
    const Real fl = floor(u);
    w = u - fl;
    i0 = wrap_index(int32_t(fl), n);
    i1 = wrap_index(i0 + 1, n);
    return;
  }
  if (!(u > Real(0))) {
    i0 = i1 = 0, w = 0;
  } else if (u >= Real(n - 1)) {
    i0 = i1 = n - 1, w = 0;
  } else {
    const Real fl = floor(u);
    i0 = int32_t(fl), i1 = i0 + 1, w = u - fl;
  }
}

// The cells of the whole grid g: cell (i, j, k)'s index in a FluidView of every cell (fluid_index).
struct WholeGridCells {
  const FluidGrid* g;
  TILLSIM_HD int64_t operator()(int32_t i, int32_t j, int32_t k) const { return int64_t(fluid_index(i, j, k, *g)); }
};

// Gradient of the total pressure at a point: trilinear interpolation of the cell-centre grad p,
// plus the background G (Pa/m), into *out. The cells are placed on the grid g; `cells` maps cell
// (i, j, k) of g to its index in f's arrays (WholeGridCells, or a rank's part of the grid), negative
// for a cell that f does not hold: then false, *out untouched.
template <class Cells>
TILLSIM_HD inline bool fluid_total_gradient_in(Vec3 x, const FluidGrid& g, const FluidParams& fp, const FluidView& f,
                                               const Cells& cells, Vec3* out) {
  int32_t i0, i1, j0, j1, k0, k1;
  Real wx, wy, wz;
  interp_axis(x.x, g.origin.x, g.inv_h.x, g.nx, g.periodic_x, i0, i1, wx);
  interp_axis(x.y, g.origin.y, g.inv_h.y, g.ny, g.periodic_y, j0, j1, wy);
  interp_axis(x.z, g.origin.z, g.inv_h.z, g.nz, 0, k0, k1, wz);
  Vec3 grad{0, 0, 0};
  for (int32_t c = 0; c < 8; ++c) {
    const int32_t ii = (c & 1) ? i1 : i0, jj = (c & 2) ? j1 : j0, kk = (c & 4) ? k1 : k0;
    const Real w = ((c & 1) ? wx : Real(1) - wx) * ((c & 2) ? wy : Real(1) - wy) * ((c & 4) ? wz : Real(1) - wz);
    if (w == Real(0)) continue;
    const int64_t q = cells(ii, jj, kk);
    if (q < 0) return false;
    grad += w * Vec3{f.gx[q], f.gy[q], f.gz[q]};
  }
  *out = grad + Vec3{fp.grad_x, fp.grad_y, 0};
  return true;
}

// The same on the arrays of the whole grid. Pa/m
TILLSIM_HD inline Vec3 fluid_total_gradient_at(Vec3 x, const FluidGrid& g, const FluidParams& fp, const FluidView& f) {
  Vec3 grad{0, 0, 0};
  fluid_total_gradient_in(x, g, fp, f, WholeGridCells{&g}, &grad);
  return grad;
}

// Grid -> grain: fluid force on the grain in slot s, f = -V grad p_total - rho_f V g (seepage plus
// buoyancy; p is the excess pressure, docs/physics.md "Fluid force on a grain"), N, into *out; the
// cells as in fluid_total_gradient_in (false, *out untouched, where one is not held).
template <class Cells>
TILLSIM_HD inline bool grain_fluid_force_in(uint32_t s, const GrainView& gv, const FluidGrid& g, const FluidParams& fp,
                                            const FluidView& f, Vec3 gravity, const Cells& cells, Vec3* out) {
  const Real r = gv.r[s];
  const Real V = Real(4) / Real(3) * kPi * r * r * r;
  Vec3 grad{0, 0, 0};
  if (!fluid_total_gradient_in(Vec3{gv.x[s], gv.y[s], gv.z[s]}, g, fp, f, cells, &grad)) return false;
  *out = (-V) * grad - (fp.rho_f * V) * gravity;
  return true;
}

// The same on the arrays of the whole grid. N
TILLSIM_HD inline Vec3 grain_fluid_force(uint32_t s, const GrainView& gv, const FluidGrid& g, const FluidParams& fp,
                                         const FluidView& f, Vec3 gravity) {
  Vec3 ff{0, 0, 0};
  grain_fluid_force_in(s, gv, g, fp, f, gravity, WholeGridCells{&g}, &ff);
  return ff;
}

// Darcy flux q = -(k/eta) grad p_total at the centre of cell c (needs f.gx/gy/gz), m/s.
TILLSIM_HD inline Vec3 fluid_darcy_flux(uint32_t c, const FluidParams& fp, const FluidView& f) {
  const Real s = -f.k[c] / fp.eta;
  return {s * (f.gx[c] + fp.grad_x), s * (f.gy[c] + fp.grad_y), s * f.gz[c]};
}

}  // namespace tillsim
