// The contact law instantiated with the CPU's lane type (src/cpu_lanes.h) against its Real
// instantiation: every lane must carry the bits of the Real evaluation of its own contact, on
// random contacts whose lanes mix the law's branches (new contacts with no history to rotate, a
// history along the normal, sticking, slipping on the Coulomb cap, the normal force clamped to
// zero, a NaN state) so that a lane mask of every kind reaches each any_lane / lane_select.
#include <gtest/gtest.h>

#include <cstring>
#include <limits>
#include <random>
#include <vector>

#include "cpu_lanes.h"
#include "tillsim/physics/contact_gather.h"

namespace tillsim {
namespace {

struct PairInput {
  Vec3 d, vi, wi, vj, wj, d_old;
  Real ri, rj;
};

bool same_bits(Real a, Real b) { return std::memcmp(&a, &b, sizeof(Real)) == 0; }

void expect_same_bits(Vec3 lanes, Vec3 real, const char* what, int c) {
  EXPECT_TRUE(same_bits(lanes.x, real.x) && same_bits(lanes.y, real.y) && same_bits(lanes.z, real.z))
      << what << " of contact " << c << ": lanes (" << lanes.x << ", " << lanes.y << ", " << lanes.z << "), Real ("
      << real.x << ", " << real.y << ", " << real.z << ")";
}

// The branch cases of the law, chosen per contact.
enum class Case { New, AlongNormal, Stick, Slip, Separating, NaN, kCount };

struct Counts {
  int no_rotation = 0, slip = 0, clamped = 0, nan = 0;
};

PairInput make_input(Case c, std::mt19937_64& rng, Counts* counts) {
  std::uniform_real_distribution<Real> u(-1, 1), rad(0.004, 0.006), frac(0.9, 0.9999);
  PairInput in;
  in.ri = rad(rng), in.rj = rad(rng);
  Vec3 dir{u(rng), u(rng), u(rng)};
  if (c == Case::AlongNormal) dir = {0, 0, 1};  // the normal on an axis: its projection leaves exact zeros
  const Real len = (in.ri + in.rj) * frac(rng) / norm(dir);
  in.d = len * dir;
  const Real v = 0.05, w = 10.0;
  in.vi = v * Vec3{u(rng), u(rng), u(rng)}, in.vj = v * Vec3{u(rng), u(rng), u(rng)};
  in.wi = w * Vec3{u(rng), u(rng), u(rng)}, in.wj = w * Vec3{u(rng), u(rng), u(rng)};
  const Real overlap = in.ri + in.rj - len;
  switch (c) {
    case Case::New:
      in.d_old = {0, 0, 0};
      ++counts->no_rotation;
      break;
    case Case::AlongNormal:
      in.d_old = {0, 0, overlap * u(rng)};
      ++counts->no_rotation;
      break;
    case Case::Stick:
      in.d_old = (1e-4 * overlap) * Vec3{u(rng), u(rng), u(rng)};
      break;
    case Case::Slip:
      in.d_old = (10 * overlap) * Vec3{u(rng), u(rng), u(rng)};
      ++counts->slip;
      break;
    case Case::Separating:  // with gamma_n, the viscous term exceeds the spring
      in.vi = in.vi + Real(1e6) * in.d;
      in.d_old = (1e-3 * overlap) * Vec3{u(rng), u(rng), u(rng)};
      ++counts->clamped;
      break;
    default:
      in.vi.y = std::numeric_limits<Real>::quiet_NaN();
      ++counts->nan;
      break;
  }
  return in;
}

void expect_lanes_equal_real(const std::vector<PairInput>& in, const SimParams& p) {
  for (size_t c = 0; c < in.size(); c += size_t(Lanes::size)) {
    auto at = [&](int i) -> const PairInput& { return in[std::min(c + size_t(i), in.size() - 1)]; };
    const Vec3T<Lanes> d = lanes_from([&](int i) { return at(i).d; });
    const ContactOutcomeT<Lanes> o = evaluate_pair<Lanes>(
        d, dot(d, d), Lanes::from([&](int i) { return at(i).ri; }), Lanes::from([&](int i) { return at(i).rj; }),
        lanes_from([&](int i) { return at(i).vi; }), lanes_from([&](int i) { return at(i).wi; }),
        lanes_from([&](int i) { return at(i).vj; }), lanes_from([&](int i) { return at(i).wj; }),
        lanes_from([&](int i) { return at(i).d_old; }), p);
    for (int i = 0; i < Lanes::size && c + size_t(i) < in.size(); ++i) {
      const PairInput& x = in[c + size_t(i)];
      const ContactOutcome r = evaluate_pair(x.d, dot(x.d, x.d), x.ri, x.rj, x.vi, x.wi, x.vj, x.wj, x.d_old, p);
      expect_same_bits(lane(o.force, i), r.force, "force", int(c) + i);
      expect_same_bits(lane(o.torque, i), r.torque, "torque", int(c) + i);
      expect_same_bits(lane(o.delta_t, i), r.delta_t, "tangential displacement", int(c) + i);
    }
  }
}

TEST(ContactLanes, EveryLaneHasTheBitsOfTheRealLaw) {
  std::mt19937_64 rng(4242);
  std::uniform_int_distribution<int> pick(0, int(Case::kCount) - 1);
  Counts counts;
  std::vector<PairInput> in;
  for (int k = 0; k < 4001; ++k) in.push_back(make_input(Case(pick(rng)), rng, &counts));  // odd: a short group
  EXPECT_GT(counts.no_rotation, 100);
  EXPECT_GT(counts.slip, 100);
  EXPECT_GT(counts.clamped, 100);
  EXPECT_GT(counts.nan, 100);
  for (Real gamma_n : {Real(0), Real(50)}) {
    for (Real mu : {Real(0), Real(0.5)}) {
      SimParams p;
      p.dt = 1e-6;
      p.material.E = 7e8;
      p.material.mu = mu;
      p.material.gamma_n = gamma_n;
      expect_lanes_equal_real(in, p);
    }
  }
}

// The two sides of each contact in neighbouring lanes, as the CPU pair pass evaluates them (the
// partner's side: the separation, the history and the roles of the grains reversed): their roots
// and quotients have the same inputs.
TEST(ContactLanes, TheTwoSidesOfAContactHaveTheBitsOfTheRealLaw) {
  std::mt19937_64 rng(99);
  std::uniform_int_distribution<int> pick(0, int(Case::kCount) - 1);
  Counts counts;
  std::vector<PairInput> in;
  for (int k = 0; k < 2000; ++k) {
    const PairInput a = make_input(Case(pick(rng)), rng, &counts);
    PairInput b = a;
    b.d = -a.d, b.d_old = -a.d_old;
    b.ri = a.rj, b.rj = a.ri, b.vi = a.vj, b.vj = a.vi, b.wi = a.wj, b.wj = a.wi;
    in.push_back(a);
    in.push_back(b);
  }
  SimParams p;
  p.dt = 1e-6;
  p.material.gamma_n = 50;
  expect_lanes_equal_real(in, p);
}

// The cases above do reach the branches: the Real law slips, clamps and skips the rotation on them.
TEST(ContactLanes, TheCasesTakeTheLawsBranches) {
  std::mt19937_64 rng(7);
  Counts counts;
  SimParams p;
  p.dt = 1e-6;
  p.material.gamma_n = 50;
  int slipped = 0, clamped = 0, unrotated = 0;
  for (int k = 0; k < 200; ++k) {
    for (Case c : {Case::Slip, Case::Separating, Case::New}) {
      const PairInput x = make_input(c, rng, &counts);
      const ContactOutcome r = evaluate_pair(x.d, dot(x.d, x.d), x.ri, x.rj, x.vi, x.wi, x.vj, x.wj, x.d_old, p);
      const Real dist = norm(x.d);
      const Vec3 n = (Real(1) / dist) * x.d;
      const Real fn = dot(r.force, n);
      const Real ft = norm(r.force - fn * n);
      if (c == Case::Slip) slipped += ft > Real(0.999) * p.material.mu * fn && ft > 0;
      if (c == Case::Separating) clamped += fn == 0;
      if (c == Case::New) unrotated += norm(rotate_history(x.d_old, n)) == 0;
    }
  }
  EXPECT_EQ(slipped, 200);
  EXPECT_EQ(clamped, 200);
  EXPECT_EQ(unrotated, 200);
}

}  // namespace
}  // namespace tillsim
