// The one whole-state comparator of the test suites: bit-for-bit equality of the parts of two
// states, the grain fields taken from the table (grain_fields.h), so a new field is compared
// everywhere without touching a test.
#pragma once
#include <gtest/gtest.h>

#include <cstring>
#include <string>
#include <type_traits>
#include <vector>

#include "tillsim/grain_fields.h"
#include "tillsim/state.h"

namespace tillsim::test {

// Parts of a state that expect_states_equal compares (bits of a mask).
enum StatePart : unsigned {
  kGrainsPart = 1,   // every grain field of the table
  kHistoryPart = 2,  // the tangential contact history
  kTopWallPart = 4,  // the top wall's mode and state (params.top)
  kClockPart = 8,    // time.t and time.step
  kFluidPart = 16,   // every fluid array (empty without the fluid) and the unconverged count
  kSetupPart = 32,   // name, seed, the other parameters, time settings, stop criterion
};
// What a run changes: the parts a backend or a restart must reproduce exactly.
constexpr unsigned kRunParts = kGrainsPart | kHistoryPart | kTopWallPart | kClockPart | kFluidPart;
constexpr unsigned kAllParts = kRunParts | kSetupPart;

template <class T>
bool same_bits(const T& a, const T& b) {
  static_assert(std::is_trivially_copyable_v<T>);
  return std::memcmp(&a, &b, sizeof(T)) == 0;
}
template <class T>
bool same_bits(const std::vector<T>& a, const std::vector<T>& b) {
  return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0);
}

// Every grain field of the table; the first ten differing entries are named.
inline void expect_grains_equal(const GrainArrays& a, const GrainArrays& b, const std::string& what) {
  ASSERT_EQ(a.size(), b.size()) << what << ": grain count";
  int shown = 0;
  for_each_grain_field_pair(a, b, [&](const GrainFieldInfo& f, const auto& p, const auto& q) {
    if (same_bits(p, q)) return;
    if (p.size() != q.size()) {
      ADD_FAILURE() << what << ": grains." << f.member << " has " << p.size() << " vs " << q.size() << " entries";
      return;
    }
    for (size_t i = 0; i < p.size(); ++i)
      if (!same_bits(p[i], q[i]) && shown++ < 10)
        ADD_FAILURE() << what << ": grains." << f.member << "[" << i << "]: " << +p[i] << " != " << +q[i];
  });
}

inline void expect_history_equal(const ContactHistory& a, const ContactHistory& b, const std::string& what) {
  EXPECT_TRUE(same_bits(a.offset, b.offset)) << what << ": history offsets";
  EXPECT_TRUE(same_bits(a.partner, b.partner)) << what << ": history partners";
  EXPECT_TRUE(same_bits(a.dx, b.dx)) << what << ": history dx";
  EXPECT_TRUE(same_bits(a.dy, b.dy)) << what << ": history dy";
  EXPECT_TRUE(same_bits(a.dz, b.dz)) << what << ": history dz";
}

inline void expect_top_wall_equal(const TopWall& p, const TopWall& q, const std::string& what) {
  EXPECT_EQ(p.mode, q.mode) << what << ": top wall mode";
  EXPECT_EQ(p.own_mu, q.own_mu) << what << ": top wall has its own friction";
  EXPECT_TRUE(same_bits(p.z, q.z)) << what << ": top wall z " << p.z << " vs " << q.z;
  for (auto m : {&TopWall::vz, &TopWall::mass, &TopWall::force, &TopWall::sigma0, &TopWall::sigma_amp,
                 &TopWall::sigma_freq, &TopWall::velocity, &TopWall::mu})
    EXPECT_TRUE(same_bits(p.*m, q.*m)) << what << ": top wall " << p.*m << " vs " << q.*m;
}

inline void expect_fluid_equal(const FluidState& a, const FluidState& b, const std::string& what) {
  const std::vector<Real> FluidState::*fields[] = {&FluidState::p,        &FluidState::phi,       &FluidState::dphi_dt,
                                                   &FluidState::k,        &FluidState::vx,        &FluidState::vy,
                                                   &FluidState::vz,       &FluidState::grain_fx,  &FluidState::grain_fy,
                                                   &FluidState::grain_fz, &FluidState::grain_load};
  for (size_t f = 0; f < sizeof(fields) / sizeof(fields[0]); ++f)
    EXPECT_TRUE(same_bits(a.*fields[f], b.*fields[f])) << what << ": fluid field " << f;
  EXPECT_EQ(a.unconverged, b.unconverged) << what << ": unconverged fluid steps";
}

// Everything a file holds besides the run's results.
inline void expect_setup_equal(const State& a, const State& b, const std::string& what) {
  EXPECT_EQ(a.name, b.name) << what;
  EXPECT_EQ(a.seed, b.seed) << what;
  const SimParams &p = a.params, &q = b.params;
  for (auto m : {&Material::E, &Material::mu, &Material::rho_s, &Material::gamma_n})
    EXPECT_TRUE(same_bits(p.material.*m, q.material.*m)) << what << ": material";
  EXPECT_TRUE(same_bits(p.domain.origin, q.domain.origin)) << what;
  EXPECT_TRUE(same_bits(p.domain.length, q.domain.length)) << what;
  EXPECT_EQ(p.domain.periodic_x, q.domain.periodic_x) << what;
  EXPECT_EQ(p.domain.periodic_y, q.domain.periodic_y) << what;
  EXPECT_TRUE(same_bits(p.gravity, q.gravity)) << what;
  EXPECT_EQ(p.bottom_wall, q.bottom_wall) << what;
  EXPECT_EQ(p.profile.n, q.profile.n) << what;
  for (int k = 0; k < p.profile.n && k < q.profile.n; ++k) {
    EXPECT_TRUE(same_bits(p.profile.y[k], q.profile.y[k])) << what << ": profile point " << k;
    EXPECT_TRUE(same_bits(p.profile.vx[k], q.profile.vx[k])) << what << ": profile point " << k;
  }
  EXPECT_EQ(p.max_contacts, q.max_contacts) << what;
  EXPECT_TRUE(same_bits(p.dt, q.dt)) << what;
  EXPECT_TRUE(same_bits(a.time.t_end, b.time.t_end)) << what;
  EXPECT_TRUE(same_bits(a.time.file_dt, b.time.file_dt)) << what;
  EXPECT_EQ(a.time.file_index, b.time.file_index) << what;
  EXPECT_TRUE(same_bits(a.time.dt_eps, b.time.dt_eps)) << what;
  EXPECT_EQ(a.stop.enabled, b.stop.enabled) << what;
  for (auto m : {&StopCriterion::rate, &StopCriterion::hold_time})
    EXPECT_TRUE(same_bits(a.stop.*m, b.stop.*m)) << what << ": stop criterion";
  EXPECT_TRUE(same_bits(a.stop.below_since, b.stop.below_since)) << what << ": stop criterion";
}

// The parts of two states, bit for bit; `what` names the comparison in failures.
inline void expect_states_equal(const State& a, const State& b, const std::string& what = "",
                                unsigned parts = kRunParts) {
  if (parts & kSetupPart) expect_setup_equal(a, b, what);
  if (parts & kGrainsPart) expect_grains_equal(a.grains, b.grains, what);
  if (parts & kHistoryPart) expect_history_equal(a.history, b.history, what);
  if (parts & kTopWallPart) expect_top_wall_equal(a.params.top, b.params.top, what);
  if (parts & kClockPart) {
    EXPECT_TRUE(same_bits(a.time.t, b.time.t)) << what << ": time " << a.time.t << " vs " << b.time.t;
    EXPECT_EQ(a.time.step, b.time.step) << what << ": step";
  }
  if (parts & kFluidPart) expect_fluid_equal(a.fluid, b.fluid, what);
}

}  // namespace tillsim::test
