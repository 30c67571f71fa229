// The complete host-side state of a simulation: what a file holds and a backend uploads.
// Grain arrays are structure-of-arrays in id order (index = grain id).
#pragma once
#include <string>
#include <vector>

#include "tillsim/grain_fields.h"
#include "tillsim/params.h"

namespace tillsim {

struct GrainArrays {
  // One std::vector<T> per state field of the table (grain_fields.h: unit, file section, ...).
#define TILLSIM_GRAIN_MEMBER(m, v, T, ...) std::vector<T> m;
  TILLSIM_GRAIN_STATE_FIELDS(TILLSIM_GRAIN_MEMBER)
#undef TILLSIM_GRAIN_MEMBER

  size_t size() const { return x.size(); }
  void resize(size_t n);
};

// Tangential contact history in compressed-row form, grains in id order:
// contacts of grain i are entries [offset[i], offset[i+1]).
struct ContactHistory {
  std::vector<uint64_t> offset;   // n_grains + 1
  std::vector<uint32_t> partner;  // grain id, or kWallPartnerBase + wall index
  std::vector<Real> dx, dy, dz;   // tangential displacement delta_t, m
  void clear_for(size_t n_grains) {
    offset.assign(n_grains + 1, 0);
    partner.clear();
    dx.clear();
    dy.clear();
    dz.clear();
  }
};

// The times are doubles in every build: the clock (physics/clock.h), and the times it is compared
// with (the end, the snapshot times k * file_dt).
struct TimeState {
  double t = 0;              // current simulated time, s
  double t_end = 1;          // s
  double file_dt = 0.1;      // snapshot interval, s
  int64_t step = 0;          // steps taken since t = 0
  int64_t file_index = 0;    // index of the next snapshot to write
  Real dt_eps = Real(0.07);  // safety factor of the automatic step
};

// Stop when |volumetric strain rate| stays below `rate` for `hold_time` of simulated time.
struct StopCriterion {
  int32_t enabled = 0;
  Real rate = 0;            // 1/s
  Real hold_time = 0;       // s
  double below_since = -1;  // time (s, the clock's) at which the rate first went below the threshold (-1: not below)
};

// Pore-pressure grid state (params.fluid), cells in C order [nz][ny][nx]: index (k*ny + j)*nx + i.
// Empty vectors mean "not given": upload() then starts from p = p_top(t) and the porosity of the
// grains. Everything an exact restart needs is here (phi is the porosity of the last fluid step,
// from which the next dphi/dt is taken).
struct FluidState {
  std::vector<Real> p;                             // excess pore pressure, Pa
  std::vector<Real> phi;                           // porosity (clamped), -
  std::vector<Real> dphi_dt;                       // dphi/dt over the last fluid step, 1/s
  std::vector<Real> k;                             // Kozeny-Carman permeability, m^2
  std::vector<Real> vx, vy, vz;                    // volume-weighted mean grain velocity vbar, m/s
  std::vector<Real> grain_fx, grain_fy, grain_fz;  // per grain (id order): fluid force, N
  // Derived, for the eq. 6 analysis (not read back): per grain the vertical contact load
  // (contact_load.h), N; the driver fills it before each snapshot.
  std::vector<Real> grain_load;
  int32_t unconverged = 0;  // consecutive unconverged fluid steps so far
  size_t cells() const { return p.size(); }
};

struct State {
  SimParams params;
  GrainArrays grains;
  ContactHistory history;
  TimeState time;
  StopCriterion stop;
  FluidState fluid;
  uint64_t seed = 0;         // the seed the builder used, kept for provenance
  std::string name = "sim";  // simulation name (output/NAME.outputNNNNN.bin)
};

// The largest grain radius, m (0 without grains): the contact range and the cell grid's scale.
Real largest_radius(const State& s);

}  // namespace tillsim
