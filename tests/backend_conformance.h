// Shared test bodies run once per backend (OpenMM style): each takes a backend name and checks a
// property every backend must have. test_backend_conformance.cpp instantiates them for "cpu" and
// "cuda"; the CPU suites call some of them directly.
#pragma once
#include <gtest/gtest.h>

#include <cstdio>
#include <string>

#if __has_include("tillsim/format.h")
#include "tillsim/format.h"
#define TILLSIM_TEST_HAVE_FORMAT 1
#endif

#include "test_support.h"
#include "tillsim/error.h"

namespace tillsim::conformance {

// The backend, or nullptr when it cannot be made here (not compiled in, no device).
inline std::unique_ptr<Backend> try_backend(const std::string& name, std::string* why = nullptr) {
  try {
    return make_backend(name);
  } catch (const std::exception& e) {
    if (why) *why = e.what();
    return nullptr;
  }
}

// Every grain field, the history and the top wall, bit for bit.
inline void expect_states_equal(const State& a, const State& b) {
  const GrainArrays &ga = a.grains, &gb = b.grains;
  ASSERT_EQ(ga.size(), gb.size());
  std::vector<Real> GrainArrays::*const fields[] = {
      &GrainArrays::x,  &GrainArrays::y,  &GrainArrays::z,  &GrainArrays::radius, &GrainArrays::vx,
      &GrainArrays::vy, &GrainArrays::vz, &GrainArrays::wx, &GrainArrays::wy,     &GrainArrays::wz,
      &GrainArrays::ax, &GrainArrays::ay, &GrainArrays::az, &GrainArrays::fx,     &GrainArrays::fy,
      &GrainArrays::fz, &GrainArrays::tx, &GrainArrays::ty, &GrainArrays::tz};
  const char* names[] = {"x", "y", "z", "radius", "vx", "vy", "vz", "wx", "wy", "wz",
                         "ax", "ay", "az", "fx", "fy", "fz", "tx", "ty", "tz"};
  int shown = 0;
  for (size_t f = 0; f < sizeof(fields) / sizeof(fields[0]); ++f)
    for (size_t i = 0; i < ga.size(); ++i)
      if ((ga.*fields[f])[i] != (gb.*fields[f])[i] && shown++ < 10)
        ADD_FAILURE() << names[f] << "[" << i << "]: " << (ga.*fields[f])[i] << " != " << (gb.*fields[f])[i];
  EXPECT_EQ(ga.flags, gb.flags);
  EXPECT_EQ(ga.n_contacts, gb.n_contacts);
  EXPECT_EQ(a.history.offset, b.history.offset);
  EXPECT_EQ(a.history.partner, b.history.partner);
  EXPECT_EQ(a.history.dx, b.history.dx);
  EXPECT_EQ(a.history.dy, b.history.dy);
  EXPECT_EQ(a.history.dz, b.history.dz);
  EXPECT_EQ(a.params.top.z, b.params.top.z);
  EXPECT_EQ(a.params.top.vz, b.params.top.vz);
  EXPECT_EQ(a.params.top.force, b.params.top.force);
  EXPECT_EQ(a.time.t, b.time.t);
  EXPECT_EQ(a.time.step, b.time.step);
}

// One grain on the bottom plane, damped, settles: the wall's normal force equals m g.
inline void resting_grain(const std::string& backend) {
  State s = test::empty_state({0, 0, 0}, {0.1, 0.1, 0.1}, true);
  const Real r = 0.01;
  s.params.material.E = 7e8;
  s.params.material.mu = 0.5;
  s.params.gravity = {0, 0, -9.81};
  s.params.bottom_wall = 1;
  test::add_grain(s, {0.05, 0.05, r}, r);  // touching the plane, at rest
  const Real m = test::mass_of(s, 0);
  const Real k = contact_stiffness(s.params.material.E, r, r);
  s.params.material.gamma_n = std::sqrt(k * m);  // damping ratio 1/2
  s.params.dt = Real(0.07) * test::time_scale(s);
  auto b = make_backend(backend);
  const State e = test::run(*b, s, 3000);
  const Real mg = m * 9.81;
  EXPECT_NEAR(e.grains.fz[0], mg, 1e-6 * mg);
  EXPECT_NEAR(e.grains.fx[0], 0, 1e-12 * mg);
  EXPECT_NEAR(e.grains.fy[0], 0, 1e-12 * mg);
  EXPECT_NEAR(e.grains.z[0], r - mg / k, 1e-6 * mg / k);
  EXPECT_NEAR(e.grains.vz[0], 0, 1e-6 * std::sqrt(m / k) * 9.81);
  ASSERT_EQ(e.grains.n_contacts[0], 1u);
  ASSERT_EQ(e.history.partner.size(), 1u);
  EXPECT_EQ(e.history.partner[0], kWallPartnerBase + uint32_t(kWallBottom));
  EXPECT_EQ(e.grains.x[0], 0.05);  // nothing pushed it sideways
  EXPECT_EQ(e.grains.y[0], 0.05);
}

// Same input twice on fresh backends: identical bits.
inline void deterministic(const std::string& backend) {
  const State s = test::settling_packing(11);
  auto b1 = make_backend(backend);
  auto b2 = make_backend(backend);
  const State e1 = test::run(*b1, s, 300);
  const State e2 = test::run(*b2, s, 300);
  expect_states_equal(e1, e2);
  // The same backend object, uploaded again, too.
  const State e3 = test::run(*b1, s, 300);
  expect_states_equal(e1, e3);
}

// 2N steps == N steps, download, fresh backend, upload, N steps: bit for bit, through the State
// and (when the format exists) through a file. Returns the state at 2N for further checks.
inline State restart_equals_uninterrupted(const std::string& backend, int64_t n = 200) {
  const State s = test::settling_packing(5);
  auto full = make_backend(backend);
  const State ref = test::run(*full, s, 2 * n);

  auto first = make_backend(backend);
  State mid = test::run(*first, s, n);
  EXPECT_EQ(mid.time.step, n);
  first.reset();
  auto second = make_backend(backend);
  const State restarted = test::run(*second, mid, n);
  {
    SCOPED_TRACE("restart through the State");
    expect_states_equal(ref, restarted);
  }
#if defined(TILLSIM_TEST_HAVE_FORMAT)
  {
    SCOPED_TRACE("restart through a file");
    const std::string path = ::testing::TempDir() + "tillsim_restart_" + backend + ".bin";
    write_state(mid, path);
    const State from_file = read_state(path);
    std::remove(path.c_str());
    auto third = make_backend(backend);
    expect_states_equal(ref, test::run(*third, from_file, n));
  }
#endif
  return ref;
}

}  // namespace tillsim::conformance
