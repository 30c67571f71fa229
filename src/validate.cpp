// Semantic validation of a State: every value a run depends on, with one-line messages that name
// the file, the section (docs/format.md) and the problem.
#include "tillsim/validate.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <string>
#include <type_traits>
#include <vector>

#include "tillsim/error.h"
#include "tillsim/fluid.h"
#include "tillsim/clock_rule.h"
#include "tillsim/grain_pairs.h"
#include "tillsim/physics/walls.h"
#include "tillsim/physics/watchdog.h"
#include "tillsim/timestep.h"

namespace tillsim {

namespace {

template <class T>
std::string num(T v) {  // shortest text that reads back as the same value of its type (Real, or a double time)
  char b[64];
  auto r = std::to_chars(b, b + sizeof b, v);
  return std::string(b, r.ptr);
}

std::string pct(double fraction) {  // 0.2 -> "20%"
  char b[32];
  std::snprintf(b, sizeof b, "%.3g%%", 100 * fraction);
  return b;
}

class Checker {
 public:
  explicit Checker(const std::string& where) : where_(where) {}

  [[noreturn]] void fail(const std::string& section, const std::string& msg) const {
    throw InputError(where_ + ": section '" + section + "': " + msg + "; fix the input");
  }

  // (T: Real, or double for the times, which are doubles in every build.)
  template <class T>
  void finite(const std::string& sec, T v) const {
    if (!std::isfinite(v)) fail(sec, "value " + num(v) + " is not finite");
  }
  template <class T>
  void positive(const std::string& sec, T v, const char* unit) const {
    if (!std::isfinite(v) || !(v > 0)) fail(sec, "value " + num(v) + " " + unit + " (must be finite and > 0)");
  }
  template <class T>
  void non_negative(const std::string& sec, T v, const char* unit) const {
    if (!std::isfinite(v) || !(v >= 0)) fail(sec, "value " + num(v) + " " + unit + " (must be finite and >= 0)");
  }
  void flag01(const std::string& sec, int32_t v) const {
    if (v != 0 && v != 1) fail(sec, "value " + std::to_string(v) + " (must be 0 or 1)");
  }
  void vec_finite(const std::string& sec, Vec3 v) const {
    if (!std::isfinite(v.x) || !std::isfinite(v.y) || !std::isfinite(v.z))
      fail(sec, "(" + num(v.x) + ", " + num(v.y) + ", " + num(v.z) + ") is not finite");
  }
  void size(const std::string& sec, size_t got, size_t want, const std::string& why) const {
    if (got != want)
      fail(sec, "has " + std::to_string(got) + " entries, expected " + std::to_string(want) + " (" + why + ")");
  }

 private:
  std::string where_;
};

// Contact cells per axis as the backends build them (make_cell_grid: at least 2 r_max wide, at
// most 2048 per axis); their product must fit the 32-bit cell indices.
uint64_t contact_cells(const Domain& d, Real r_max) {
  const double width = std::max(2.0 * double(r_max), 1e-300);
  uint64_t n = 1;
  for (Real L : {d.length.x, d.length.y, d.length.z})
    n *= uint64_t(std::max(1.0, std::min(std::floor(double(L) / width), 2048.0)));
  return n;
}

// Initial overlaps (a fresh input, step 0): the worst grain pair overlap relative to the smaller
// radius; above kMaxInitialOverlap the run would start with a violent, unphysical repulsion.
void check_initial_pair_overlaps(const OverlapScan& scan, const Checker& c) {
  if (scan.worst > double(kMaxInitialOverlap))
    c.fail("grains/x", "grains " + std::to_string(scan.worst_i) + " and " + std::to_string(scan.worst_j) +
                           " overlap by " + pct(scan.worst) + " of the smaller radius at the start (the worst of " +
                           std::to_string(scan.above) + " pairs above the bound of " + pct(double(kMaxInitialOverlap)) +
                           "): move the grains apart or shrink them (a looser initial packing)");
}

// Deep overlaps in a snapshot (any step): a pair beyond the watchdog's overlap bound is no state a
// run reaches (the watchdog stops it first), but an edited or damaged file; run from, it would
// blow the grains apart at once and fail much later for another reason.
void check_snapshot_pair_overlaps(const OverlapScan& scan, const Checker& c) {
  const double bound = double(WatchdogLimits{}.overlap_fraction);
  if (scan.worst > bound)
    c.fail("grains/x", "grains " + std::to_string(scan.worst_i) + " and " + std::to_string(scan.worst_j) +
                           " overlap by " + pct(scan.worst) + " of the smaller radius, beyond the " + pct(bound) +
                           " a run ever reaches (the watchdog stops it there): the file was edited or damaged; "
                           "move the grains apart or continue from an earlier snapshot");
}

// A grain overlapping more grains than its history can hold stops a backend at its first step
// (grains heaped on one point, a damaged state): refused up front, at any step.
void check_contact_room(const State& s, const OverlapScan& scan, const Checker& c) {
  if (scan.first_over_cap == SIZE_MAX) return;
  c.fail("grains/x", "grain " + std::to_string(scan.first_over_cap) +
                         " overlaps more than params/max_contacts = " + std::to_string(s.params.max_contacts) +
                         " other grains (grains heaped on top of each other): move the grains apart, or raise "
                         "params/max_contacts");
}

// Grain-wall overlaps of the walls active at a fresh start, relative to the grain's radius.
void check_initial_wall_overlaps(const State& s, const Checker& c) {
  const GrainArrays& g = s.grains;
  const Domain& d = s.params.domain;
  const Real L[3] = {d.length.x, d.length.y, d.length.z}, o[3] = {d.origin.x, d.origin.y, d.origin.z};
  const bool per[3] = {d.periodic_x != 0, d.periodic_y != 0, false};
  const Real r_min_wall_ratio = kMaxInitialOverlap;
  for (size_t i = 0; i < g.size(); ++i) {
    const Real r = g.radius[i];
    struct W {
      bool on;
      Real delta;
      const char* name;
    } walls[] = {
        {s.params.bottom_wall != 0, r - (g.z[i] - d.origin.z), wall_name(kWallBottom)},
        {s.params.top.mode != int32_t(TopWallMode::kNone), r - (Real(s.params.top.z) - g.z[i]), wall_name(kWallTop)},
        {!per[0], r - (g.x[i] - o[0]), wall_name(kWallXMin)},
        {!per[0], r - (o[0] + L[0] - g.x[i]), wall_name(kWallXMax)},
        {!per[1], r - (g.y[i] - o[1]), wall_name(kWallYMin)},
        {!per[1], r - (o[1] + L[1] - g.y[i]), wall_name(kWallYMax)}};
    for (const W& w : walls)
      if (w.on && w.delta > r_min_wall_ratio * r)
        c.fail("grains/x", "grain " + std::to_string(i) + " overlaps the " + w.name + " by " +
                               pct(double(w.delta / r)) + " of its radius at the start (bound " +
                               pct(double(kMaxInitialOverlap)) + "): move it away from the wall or shrink it");
  }
}

void check_meta(const State& s, const Checker& c) {
  if (!valid_simulation_name(s.name))
    c.fail("meta/name", "name '" + s.name + "' is not usable (1.." + std::to_string(kMaxNameLength) +
                            " characters from A-Z a-z 0-9 . _ -, not '.' or '..')");
}

void check_time(const State& s, const Checker& c) {
  const SimParams& p = s.params;
  const TimeState& t = s.time;
  if (!std::isfinite(t.t) || t.t < 0) c.fail("time/t", "time " + num(t.t) + " s (must be finite and >= 0)");
  if (!std::isfinite(t.t_end)) c.fail("time/t_end", "value " + num(t.t_end) + " is not finite");
  if (!std::isfinite(p.dt) || p.dt < 0)  // (before the rules that use it)
    c.fail("params/dt", "time step " + num(p.dt) + " s (must be finite and >= 0; 0 means automatic)");
  // A run stops at the first step at or past t_end, so its final snapshot may lie up to one step
  // past t_end (1.5 dt allows for rounding); anything earlier is a bad setting.
  if (t.t_end + Real(1.5) * p.dt < t.t)
    c.fail("time/t_end", "end time " + num(t.t_end) + " s is before the current time time/t = " + num(t.t) + " s");
  c.positive("time/file_dt", t.file_dt, "s");
  c.positive("time/dt_eps", t.dt_eps, "");
  if (t.step < 0) c.fail("time/step", "value " + std::to_string(t.step) + " (must be >= 0)");
  if (t.file_index < 0) c.fail("time/file_index", "value " + std::to_string(t.file_index) + " (must be >= 0)");
  if (p.max_contacts < kMinMaxContacts || p.max_contacts > kMaxMaxContacts)
    c.fail("params/max_contacts", "value " + std::to_string(p.max_contacts) + " (must be " +
                                      std::to_string(kMinMaxContacts) + ".." + std::to_string(kMaxMaxContacts) + ")");

  if (p.dt > 0 && p.dt > t.file_dt)
    c.fail("params/dt", "time step " + num(p.dt) + " s is longer than the snapshot interval time/file_dt = " +
                            num(t.file_dt) + " s (use a smaller dt, 0 for the automatic step, or a longer file_dt)");
  if (p.dt > 0 && double(t.t_end - t.t) / double(p.dt) > 9.0e15)
    c.fail("time/t_end", "reaching t_end = " + num(t.t_end) + " s with dt = " + num(p.dt) +
                             " s takes more than 9e15 steps (the 64-bit step counter and the clock would lose "
                             "precision): use an earlier t_end");
  if (double(t.t_end - t.t) / double(t.file_dt) > kMaxSnapshots)
    c.fail("time/file_dt", "snapshots every " + num(t.file_dt) + " s from t = " + num(t.t) +
                               " s to t_end = " + num(t.t_end) + " s would be more than " + num(Real(kMaxSnapshots)) +
                               " snapshots: use a longer file_dt or an earlier t_end");
  if (double(std::max(t.t, t.t_end)) / double(t.file_dt) > kMaxOutputIndex)
    c.fail("time/file_dt", "the output times k * file_dt = k * " + num(t.file_dt) + " s reach t_end = " + num(t.t_end) +
                               " s only at k > 2^52, where they are no longer distinct: use a longer "
                               "file_dt, or bring the clock near 0 (subtract a constant from time/t and time/t_end)");
}

// The clock t += dt (in double in every build: physics/clock.h) must advance by dt, up to
// rounding: at t = 1e12 s the spacing of doubles is 1.2e-4 s and t + 1e-6 == t, so a run would
// never reach t_end; a step of a few spacings is rounded to a whole number of them at every step,
// a drift of the clock. Refused when a step's error, as the double clock rounds it over the run,
// exceeds kMaxClockStepError (clock_rule.h). The step is the grains' Real dt, which the clock adds
// exactly as a double.
void check_clock(const State& s, const Checker& c) {
  const TimeState& t = s.time;
  const Real dt = s.params.dt > 0 ? s.params.dt : t.dt_eps * critical_time_step(s);
  const double error = clock_step_error<double>(t.t, t.t_end, double(dt));
  if (error <= kMaxClockStepError) return;
  const double big = std::max(t.t, t.t_end);
  const double spacing = std::nextafter(big, std::numeric_limits<double>::infinity()) - big;
  c.fail("time/t", "the step dt = " + num(dt) + " s" + (s.params.dt > 0 ? "" : " (automatic)") +
                       " does not advance the clock at t = " + num(big) + " s, where times are " + num(spacing) +
                       " s apart (t + dt " +
                       (std::isinf(error) ? std::string("rounds to t") : "is off by " + pct(error) + " of dt") +
                       "; at most " + pct(kMaxClockStepError) +
                       "): bring the clock near 0 (subtract a "
                       "constant from time/t and time/t_end) or use a step of a whole number of spacings");
}

void check_material_domain(const SimParams& p, const Checker& c) {
  c.positive("material/E", p.material.E, "Pa");
  c.non_negative("material/mu", p.material.mu, "");
  c.positive("material/rho_s", p.material.rho_s, "kg/m^3");
  c.non_negative("material/gamma_n", p.material.gamma_n, "N s/m");

  const Domain& d = p.domain;
  c.vec_finite("domain/origin", d.origin);
  const Real L[3] = {d.length.x, d.length.y, d.length.z};
  for (int a = 0; a < 3; ++a)
    if (!std::isfinite(L[a]) || !(L[a] > 0))
      c.fail("domain/length",
             std::string("length along ") + "xyz"[a] + " is " + num(L[a]) + " m (must be finite and > 0)");
  c.flag01("domain/periodic", d.periodic_x);
  c.flag01("domain/periodic", d.periodic_y);
  c.vec_finite("gravity", p.gravity);
}

void check_walls(const SimParams& p, const Checker& c) {
  c.flag01("walls/bottom", p.bottom_wall);
  const TopWall& w = p.top;
  if (w.mode < int32_t(TopWallMode::kNone) || w.mode > int32_t(TopWallMode::kVelocity))
    c.fail("walls/top/mode", "mode " + std::to_string(w.mode) + " (must be 0 none, 1 fixed, 2 stress or 3 velocity)");
  c.finite("walls/top/z", w.z);
  c.finite("walls/top/vz", w.vz);
  c.finite("walls/top/mass", w.mass);
  c.finite("walls/top/force", w.force);
  c.finite("walls/top/sigma0", w.sigma0);
  c.finite("walls/top/sigma_amp", w.sigma_amp);
  c.finite("walls/top/sigma_freq", w.sigma_freq);
  c.finite("walls/top/velocity", w.velocity);
  if (w.own_mu && !(std::isfinite(w.mu) && w.mu >= 0))
    c.fail("walls/top/mu", "Coulomb coefficient " + num(w.mu) +
                               " of the top wall (must be finite and >= 0; 0: frictionless; leave the section out "
                               "for the grains' material/mu)");
  if (w.mode == int32_t(TopWallMode::kStress) && !(w.mass > 0))
    c.fail("walls/top/mass", "mass " + num(w.mass) + " kg with a stress-controlled top wall (must be > 0)");
  if (w.mode != int32_t(TopWallMode::kNone) && !(w.z > p.domain.origin.z))
    c.fail("walls/top/z",
           "top wall at z = " + num(w.z) + " m is not above the domain bottom z = " + num(p.domain.origin.z) + " m");
}

void check_profile(const SimParams& p, const Checker& c) {
  const VelocityProfile& pr = p.profile;
  const Domain& d = p.domain;
  if (pr.n < 0 || pr.n > kMaxProfilePoints)
    c.fail("profile/y", "has " + std::to_string(pr.n) + " points (at most " + std::to_string(kMaxProfilePoints) + ")");
  for (int k = 0; k < pr.n; ++k) {
    if (!std::isfinite(pr.y[k]))
      c.fail("profile/y", "point " + std::to_string(k) + " has y = " + num(pr.y[k]) + " m (must be finite)");
    if (!std::isfinite(pr.vx[k]))
      c.fail("profile/vx", "point " + std::to_string(k) + " has vx = " + num(pr.vx[k]) + " m/s (must be finite)");
    if (pr.y[k] < d.origin.y || pr.y[k] > d.origin.y + d.length.y)
      c.fail("profile/y", "point " + std::to_string(k) + " has y = " + num(pr.y[k]) + " m, outside the domain [" +
                              num(d.origin.y) + ", " + num(d.origin.y + d.length.y) +
                              "] m (the profile is constant beyond its end points: give points inside the domain)");
    if (k > 0 && !(pr.y[k] > pr.y[k - 1]))
      c.fail("profile/y", "y is not strictly increasing: point " + std::to_string(k) + " has y = " + num(pr.y[k]) +
                              " m after " + num(pr.y[k - 1]) + " m");
  }
}

void check_stop(const StopCriterion& st, const Checker& c) {
  c.flag01("stop/enabled", st.enabled);
  c.non_negative("stop/rate", st.rate, "1/s");
  c.non_negative("stop/hold_time", st.hold_time, "s");
  c.finite("stop/below_since", st.below_since);
}

// Every field of the table has one entry per grain (grains/x defines the count).
void check_grain_counts(const GrainArrays& g, const Checker& c) {
  const size_t n = g.x.size();
  const std::string per = "one per grain, " + std::to_string(n) + " grains";
  if (n == 0) c.fail("grains/x", "the file holds no grains (at least one is needed)");
  if (n >= size_t(kMaxGrains))
    c.fail("grains/x", "too many grains (" + std::to_string(n) + "): grain ids are 32-bit, at most " +
                           std::to_string(kMaxGrains - 1) + " grains; split the domain into several runs");
  for_each_grain_field(g, [&](const GrainFieldInfo& f, const auto& a) {
    if (static_cast<const void*>(&a) != static_cast<const void*>(&g.x)) c.size(f.section, a.size(), n, per);
  });
}

// The table's Positive rule (the radius: finite and > 0).
void check_grain_positive(const GrainArrays& g, const Checker& c) {
  for_each_grain_field(g, [&](const GrainFieldInfo& f, const auto& a) {
    if constexpr (std::is_same_v<typename std::decay_t<decltype(a)>::value_type, Real>) {
      if (f.check != GrainCheck::Positive) return;
      for (size_t i = 0; i < a.size(); ++i)
        if (!std::isfinite(a[i]) || !(a[i] > 0))
          c.fail(f.section, "grain " + std::to_string(i) + " has " + f.quantity + " " + num(a[i]) + " " + f.unit +
                                " (must be finite and > 0)");
    }
  });
}

// A column of Real values, or of doubles (the times and the top wall's position: doubles in every
// build, physics/clock.h).
class FloatColumn {
 public:
  FloatColumn(const Real* v) : real_(v) {}  // NOLINT: implicit, a Real array is the usual column
  static FloatColumn of_double(const double* v) {
    FloatColumn c(nullptr);
    c.wide_ = v;
    return c;
  }
  bool finite(size_t i) const { return wide_ ? std::isfinite(wide_[i]) : std::isfinite(real_[i]); }
  std::string text(size_t i) const { return wide_ ? num(wide_[i]) : num(real_[i]); }

 private:
  const Real* real_ = nullptr;
  const double* wide_ = nullptr;
};

// One floating-point section of the state: up to 3 columns of equal length (the components of an
// (n,3) section), a scalar being one column of length 1. `entry` names a row ("grain", "cell",
// "entry", "point"; "" for a scalar or a fixed vector).
struct FloatSection {
  std::string section;
  const char* entry;
  const char* quantity;
  const char* unit;
  std::vector<FloatColumn> cols;
  size_t rows;
};

void add_scalars(std::vector<FloatSection>& out, const std::string& sec, const char* unit,
                 std::initializer_list<const Real*> parts) {
  out.push_back(FloatSection{sec, "", "value", unit, std::vector<FloatColumn>(parts.begin(), parts.end()), 1});
}

// A double scalar in every build (the times, the top wall's position).
void add_double(std::vector<FloatSection>& out, const std::string& sec, const char* unit, const double* v) {
  out.push_back(FloatSection{sec, "", "value", unit, {FloatColumn::of_double(v)}, 1});
}

void add_array(std::vector<FloatSection>& out, const std::string& sec, const char* entry, const char* quantity,
               const char* unit, std::initializer_list<const std::vector<Real>*> cols) {
  FloatSection f{sec, entry, quantity, unit, {}, cols.size() ? (*cols.begin())->size() : 0};
  for (const std::vector<Real>* a : cols) {
    f.cols.push_back(a->data());
    f.rows = std::min(f.rows, a->size());  // (sizes are checked by their own rules)
  }
  out.push_back(f);
}

// Every floating-point section of the format (docs/format.md), in file order: the one list that
// "finite values everywhere" is checked against. The grain sections come from the table of
// grain_fields.h, so a new grain field is checked without a line here.
std::vector<FloatSection> floating_sections(const State& s) {
  const SimParams& p = s.params;
  const TimeState& t = s.time;
  std::vector<FloatSection> out;
  add_double(out, "time/t", "s", &t.t);
  add_double(out, "time/t_end", "s", &t.t_end);
  add_double(out, "time/file_dt", "s", &t.file_dt);
  add_scalars(out, "time/dt_eps", "", {&t.dt_eps});
  add_scalars(out, "params/dt", "s", {&p.dt});
  add_scalars(out, "material/E", "Pa", {&p.material.E});
  add_scalars(out, "material/mu", "", {&p.material.mu});
  add_scalars(out, "material/rho_s", "kg/m^3", {&p.material.rho_s});
  add_scalars(out, "material/gamma_n", "N s/m", {&p.material.gamma_n});
  add_scalars(out, "domain/origin", "m", {&p.domain.origin.x, &p.domain.origin.y, &p.domain.origin.z});
  add_scalars(out, "domain/length", "m", {&p.domain.length.x, &p.domain.length.y, &p.domain.length.z});
  add_scalars(out, "gravity", "m/s^2", {&p.gravity.x, &p.gravity.y, &p.gravity.z});
  add_double(out, "walls/top/z", "m", &p.top.z);
  add_scalars(out, "walls/top/vz", "m/s", {&p.top.vz});
  add_scalars(out, "walls/top/mass", "kg", {&p.top.mass});
  add_scalars(out, "walls/top/force", "N", {&p.top.force});
  add_scalars(out, "walls/top/sigma0", "Pa", {&p.top.sigma0});
  add_scalars(out, "walls/top/sigma_amp", "Pa", {&p.top.sigma_amp});
  add_scalars(out, "walls/top/sigma_freq", "Hz", {&p.top.sigma_freq});
  add_scalars(out, "walls/top/velocity", "m/s", {&p.top.velocity});
  if (p.top.own_mu) add_scalars(out, "walls/top/mu", "", {&p.top.mu});
  const size_t np = size_t(std::clamp(p.profile.n, 0, kMaxProfilePoints));
  out.push_back(FloatSection{"profile/y", "point", "y", "m", {p.profile.y}, np});
  out.push_back(FloatSection{"profile/vx", "point", "vx", "m/s", {p.profile.vx}, np});
  add_scalars(out, "stop/rate", "1/s", {&s.stop.rate});
  add_scalars(out, "stop/hold_time", "s", {&s.stop.hold_time});
  add_double(out, "stop/below_since", "s", &s.stop.below_since);
  for_each_grain_field(s.grains, [&](const GrainFieldInfo& f, const auto& a) {
    if constexpr (std::is_same_v<typename std::decay_t<decltype(a)>::value_type, Real>) {
      if (f.comp <= 0) out.push_back(FloatSection{f.section, "grain", f.quantity, f.unit, {}, a.size()});
      out.back().cols.push_back(a.data());
      out.back().rows = std::min(out.back().rows, a.size());
    }
  });
  const ContactHistory& h = s.history;
  add_array(out, "history/delta_t", "entry", "tangential displacement", "m", {&h.dx, &h.dy, &h.dz});
  const FluidParams& f = p.fluid;
  add_scalars(out, "fluid/eta", "Pa s", {&f.eta});
  add_scalars(out, "fluid/beta_f", "1/Pa", {&f.beta_f});
  add_scalars(out, "fluid/k_c", "m^2", {&f.k_c});
  add_scalars(out, "fluid/rho_f", "kg/m^3", {&f.rho_f});
  add_scalars(out, "fluid/phi_min", "", {&f.phi_min});
  add_scalars(out, "fluid/phi_max", "", {&f.phi_max});
  add_scalars(out, "fluid/p_top", "Pa", {&f.p_top});
  add_scalars(out, "fluid/p_top_amp", "Pa", {&f.p_top_amp});
  add_scalars(out, "fluid/p_top_freq", "Hz", {&f.p_top_freq});
  add_scalars(out, "fluid/gradient", "Pa/m", {&f.grad_x, &f.grad_y});
  add_scalars(out, "fluid/tolerance", "", {&f.tolerance});
  const FluidState& fs = s.fluid;
  add_array(out, "fluid/pressure", "cell", "pressure", "Pa", {&fs.p});
  add_array(out, "fluid/porosity", "cell", "porosity", "", {&fs.phi});
  add_array(out, "fluid/dphi_dt", "cell", "dphi/dt", "1/s", {&fs.dphi_dt});
  add_array(out, "fluid/permeability", "cell", "permeability", "m^2", {&fs.k});
  add_array(out, "fluid/velocity", "cell", "mean grain velocity", "m/s", {&fs.vx, &fs.vy, &fs.vz});
  add_array(out, "fluid/grain_load", "grain", "vertical contact load", "N", {&fs.grain_load});
  add_array(out, "fluid/grain_force", "grain", "fluid force", "N", {&fs.grain_fx, &fs.grain_fy, &fs.grain_fz});
  return out;
}

// "Finite values everywhere", in one place: the first non-finite value of any floating-point
// section, named by section and row ("section 'fluid/grain_force': grain 5 has fluid force
// (0, nan, 0) N (must be finite)").
void check_finite_everywhere(const State& s, const Checker& c) {
  for (const FloatSection& f : floating_sections(s))
    for (size_t i = 0; i < f.rows; ++i) {
      bool ok = true;
      for (const FloatColumn& col : f.cols) ok = ok && col.finite(i);
      if (ok) continue;
      std::string v = f.cols.size() > 1 ? "(" : "";
      for (size_t k = 0; k < f.cols.size(); ++k) v += (k ? ", " : "") + f.cols[k].text(i);
      if (f.cols.size() > 1) v += ")";
      const std::string unit = *f.unit ? std::string(" ") + f.unit : "";
      const std::string row = *f.entry ? std::string(f.entry) + " " + std::to_string(i) + " has " : "";
      c.fail(f.section, row + f.quantity + " " + v + unit + " (must be finite)");
    }
}

// Positions inside the domain (periodic axes half-open) and known flag bits.
void check_grain_places(const State& s, const Checker& c) {
  const GrainArrays& g = s.grains;
  const Domain& d = s.params.domain;
  const Real o[3] = {d.origin.x, d.origin.y, d.origin.z}, L[3] = {d.length.x, d.length.y, d.length.z};
  const bool periodic[3] = {d.periodic_x != 0, d.periodic_y != 0, false};
  const std::vector<Real>* pos[3] = {&g.x, &g.y, &g.z};
  for (size_t i = 0; i < g.size(); ++i) {
    for (int a = 0; a < 3; ++a) {
      const Real v = (*pos[a])[i], lo = o[a], hi = o[a] + L[a];
      const bool inside = periodic[a] ? (v >= lo && v < hi) : (v >= lo && v <= hi);
      if (!inside)
        c.fail("grains/x", "grain " + std::to_string(i) + " at " + "xyz"[a] + " = " + num(v) +
                               " m is outside the domain [" + num(lo) + ", " + num(hi) +
                               (periodic[a] ? ") on periodic axis " : "] on axis ") + "xyz"[a]);
    }
    if (g.flags[i] & ~kKnownGrainFlags)
      c.fail("grains/flags", "grain " + std::to_string(i) + " has unknown flag bits " + std::to_string(g.flags[i]) +
                                 " (known: 1 FIXED, 2 DRIVEN)");
  }
}

void check_cell_grid(const State& s, const Checker& c) {
  Real r_max = 0;
  size_t i_max = 0;
  for (size_t i = 0; i < s.grains.size(); ++i)
    if (s.grains.radius[i] > r_max) r_max = s.grains.radius[i], i_max = i;
  // A periodic axis needs 3 contact cells (make_cell_grid), or a grain would meet its own image.
  const Domain& d = s.params.domain;
  const Real L[2] = {d.length.x, d.length.y};
  const bool periodic[2] = {d.periodic_x != 0, d.periodic_y != 0};
  for (int a = 0; a < 2; ++a)
    if (periodic[a] && !(double(L[a]) >= 3.0 * 2.0 * double(r_max)))
      c.fail("domain/length", std::string("the periodic axis ") + "xy"[a] + " is " + num(L[a]) +
                                  " m long, shorter than 3 contact cells of 2 r_max = " + num(2 * r_max) +
                                  " m (grain " + std::to_string(i_max) + " has radius " + num(r_max) +
                                  " m): use a longer domain along " + "xy"[a] +
                                  ", make the axis non-periodic, "
                                  "or smaller grains");
  const uint64_t cells = contact_cells(s.params.domain, r_max);
  if (cells > uint64_t(UINT32_MAX))
    c.fail("domain/length", "the contact cell grid (cells of 2 r_max = " + num(2 * r_max) + " m) would have " +
                                std::to_string(cells) +
                                " cells, more than 32-bit cell indices allow: use a smaller domain or larger grains");
}

void check_history(const State& s, const Checker& c) {
  const ContactHistory& h = s.history;
  const size_t n = s.grains.size(), m = h.partner.size();
  c.size("history/offset", h.offset.size(), n + 1, "number of grains + 1");
  c.size("history/delta_t", h.dx.size(), m, "one per entry of history/partner");
  c.size("history/delta_t", h.dy.size(), m, "one per entry of history/partner");
  c.size("history/delta_t", h.dz.size(), m, "one per entry of history/partner");
  if (h.offset[0] != 0) c.fail("history/offset", "first offset is " + std::to_string(h.offset[0]) + " (must be 0)");
  for (size_t i = 0; i < n; ++i) {
    const uint64_t b = h.offset[i], e = h.offset[i + 1];
    if (e < b)
      c.fail("history/offset", "offsets are not monotone: grain " + std::to_string(i) + " has offsets " +
                                   std::to_string(b) + " .. " + std::to_string(e));
    if (e > m)
      c.fail("history/offset", "grain " + std::to_string(i) + " ends at offset " + std::to_string(e) + ", beyond the " +
                                   std::to_string(m) + " entries of history/partner");
    if (e - b > uint64_t(s.params.max_contacts))
      c.fail("history/offset",
             "grain " + std::to_string(i) + " has " + std::to_string(e - b) +
                 " history entries, more than params/max_contacts = " + std::to_string(s.params.max_contacts));
    for (uint64_t k = b; k < e; ++k) {
      const uint32_t q = h.partner[k];
      const bool grain = q < n && q != i;
      const bool wall = q >= kWallPartnerBase && q - kWallPartnerBase < uint32_t(kMaxWalls);
      if (!grain && !wall)
        c.fail("history/partner", "entry " + std::to_string(k) + " of grain " + std::to_string(i) + " has partner " +
                                      std::to_string(q) + " (must be another grain id < " + std::to_string(n) +
                                      " or a wall code " + std::to_string(kWallPartnerBase) + "+0.." +
                                      std::to_string(kMaxWalls - 1) + ")");
      if (!std::isfinite(h.dx[k]) || !std::isfinite(h.dy[k]) || !std::isfinite(h.dz[k]))
        c.fail("history/delta_t", "entry " + std::to_string(k) + " of grain " + std::to_string(i) + " is not finite");
    }
  }
  if (h.offset[n] != m)
    c.fail("history/offset", "last offset is " + std::to_string(h.offset[n]) + ", but history/partner has " +
                                 std::to_string(m) + " entries (they must be equal)");
}

}  // namespace

bool valid_simulation_name(const std::string& name) {
  if (name.empty() || name.size() > kMaxNameLength || name == "." || name == "..") return false;
  for (char c : name) {
    const bool ok =
        (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' || c == '_' || c == '-';
    if (!ok) return false;
  }
  return true;
}

// One check per part of the state, in the order of docs/format.md; the first problem is reported.
void validate_state(const State& s, const std::string& where) {
  const Checker c(where);
  check_meta(s, c);
  check_time(s, c);
  check_material_domain(s.params, c);
  check_walls(s.params, c);
  check_profile(s.params, c);
  check_stop(s.stop, c);
  check_grain_counts(s.grains, c);
  check_finite_everywhere(s, c);
  check_grain_positive(s.grains, c);
  check_grain_places(s, c);
  check_cell_grid(s, c);
  check_clock(s, c);
  const OverlapScan scan = scan_overlaps(s, uint32_t(s.params.max_contacts), double(kMaxInitialOverlap));
  if (s.time.step == 0) {
    check_initial_pair_overlaps(scan, c);
    check_initial_wall_overlaps(s, c);
  }
  check_contact_room(s, scan, c);
  check_snapshot_pair_overlaps(scan, c);
  check_history(s, c);
  validate_fluid(s, where);  // pore-pressure grid (params.fluid)
}

}  // namespace tillsim
