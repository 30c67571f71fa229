// tillsim binary format (version 2; version 1 read): section I/O (read_sections/write_sections) and
// the State <-> sections mapping. The byte layout is specified in docs/format.md;
// python/tillsim/format.py mirrors it.
#include "tillsim/format.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <iostream>
#include <limits>
#include <map>
#include <memory>
#include <set>
#include <sstream>
#include <type_traits>

#include "tillsim/atomic_file.h"
#include "tillsim/error.h"
#include "tillsim/section_table.h"
#include "tillsim/validate.h"

#if !defined(__BYTE_ORDER__) || __BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__
#error "tillsim's format code assumes a little-endian host"
#endif

namespace tillsim {

size_t dtype_size(DType t) {
  switch (t) {
    case DType::kF64:
      return 8;
    case DType::kF32:
      return 4;
    case DType::kI32:
      return 4;
    case DType::kU32:
      return 4;
    case DType::kI64:
      return 8;
    case DType::kU64:
      return 8;
    case DType::kU8:
      return 1;
  }
  return 0;
}

const char* dtype_name(DType t) {
  switch (t) {
    case DType::kF64:
      return "f64";
    case DType::kF32:
      return "f32";
    case DType::kI32:
      return "i32";
    case DType::kU32:
      return "u32";
    case DType::kI64:
      return "i64";
    case DType::kU64:
      return "u64";
    case DType::kU8:
      return "u8";
  }
  return "?";
}

uint64_t Section::count() const {
  uint64_t c = 1;
  for (int d = 0; d < ndim && d < kMaxSectionDims; ++d) c *= shape[d];
  return c;
}

namespace {

// ---------------------------------------------------------------------------------------------
// Small helpers

[[noreturn]] void input_error(const std::string& path, const std::string& msg) {
  throw InputError(path + ": " + msg + "; fix the input");
}

[[noreturn]] void section_error(const std::string& path, const std::string& name, const std::string& msg) {
  input_error(path, "section '" + name + "': " + msg);
}

// CRC32 (zlib) of n bytes, continuing from crc (start: 0).
uint32_t crc_of(const unsigned char* p, size_t n, uint32_t crc = 0) { return payload_crc(p, n, crc); }

std::string hex32(uint32_t v) {
  char b[16];
  std::snprintf(b, sizeof b, "0x%08x", v);
  return b;
}

std::string shape_str(uint8_t ndim, const uint64_t* shape) {
  std::string s = "[";
  for (int d = 0; d < ndim; ++d) {
    if (d) s += ",";
    s += std::to_string(shape[d]);
  }
  return s + "]";
}

bool valid_dtype(uint8_t code) { return dtype_size(DType(code)) != 0; }

bool valid_section_name(const std::string& n) {
  if (n.empty() || n.size() >= kSectionNameBytes) return false;
  for (char c : n)
    if (c < 0x21 || c > 0x7e) return false;
  return true;
}

struct FileCloser {
  void operator()(std::FILE* f) const {
    if (f) std::fclose(f);
  }
};
using File = std::unique_ptr<std::FILE, FileCloser>;

// ---------------------------------------------------------------------------------------------
// Section builders (writer side)

Section make_section(const std::string& name, DType t, std::initializer_list<uint64_t> shape, const void* data,
                     size_t n_elems) {
  Section s;
  s.name = name;
  s.dtype = t;
  s.ndim = uint8_t(shape.size());
  int d = 0;
  for (uint64_t e : shape) s.shape[d++] = e;
  s.data.resize(n_elems * dtype_size(t));
  if (!s.data.empty()) std::memcpy(s.data.data(), data, s.data.size());
  return s;
}

Section f64_scalar(const std::string& name, double v) { return make_section(name, DType::kF64, {}, &v, 1); }
Section i32_scalar(const std::string& name, int32_t v) { return make_section(name, DType::kI32, {}, &v, 1); }
Section i64_scalar(const std::string& name, int64_t v) { return make_section(name, DType::kI64, {}, &v, 1); }
Section u64_scalar(const std::string& name, uint64_t v) { return make_section(name, DType::kU64, {}, &v, 1); }
Section f64_vec3(const std::string& name, Vec3 v) {
  const double d[3] = {double(v.x), double(v.y), double(v.z)};
  return make_section(name, DType::kF64, {3}, d, 3);
}
Section f64_array(const std::string& name, const Real* v, size_t n) {
  std::vector<double> d(v, v + n);
  return make_section(name, DType::kF64, {n}, d.data(), n);
}
Section f64_rows3(const std::string& name, const std::vector<Real>& a, const std::vector<Real>& b,
                  const std::vector<Real>& c) {
  const size_t n = a.size();
  std::vector<double> d(3 * n);
  for (size_t i = 0; i < n; ++i) {
    d[3 * i] = double(a[i]);
    d[3 * i + 1] = double(b[i]);
    d[3 * i + 2] = double(c[i]);
  }
  return make_section(name, DType::kF64, {n, 3}, d.data(), 3 * n);
}

void require_size(const char* what, size_t got, size_t want) {
  if (got != want)
    throw RunError(std::string("write_state: internal error: ") + what + " has " + std::to_string(got) +
                   " entries, expected " + std::to_string(want));
}

// The file type of a grain column: Real is stored as float64, integers as they are.
template <class T>
using Stored = std::conditional_t<std::is_same_v<T, Real>, double, T>;
template <class T>
DType stored_dtype() {
  return std::is_same_v<T, uint32_t> ? DType::kU32 : DType::kF64;
}

// Entries per row of a grain section: 1 for a 1-D section (n), else its component count (n,3).
size_t grain_row_width(const GrainFieldInfo& f) {
  const int cols = grain_section_columns(size_t(&f - kGrainFields));
  return cols > 0 ? size_t(cols) : 1;
}

// The grain/ sections, in table order (grain_fields.h); a section opens at its first component.
void append_grain_sections(const GrainArrays& g, std::vector<Section>& out) {
  const size_t n = g.size();
  for_each_grain_field(g, [&](const GrainFieldInfo& f, const auto& a) {
    using T = typename std::decay_t<decltype(a)>::value_type;
    const size_t width = grain_row_width(f), c = f.comp > 0 ? size_t(f.comp) : 0;
    if (f.comp <= 0) {
      const std::vector<Stored<T>> zeros(n * width);
      out.push_back(f.comp < 0 ? make_section(f.section, stored_dtype<T>(), {n}, zeros.data(), n)
                               : make_section(f.section, stored_dtype<T>(), {n, width}, zeros.data(), n * width));
    }
    unsigned char* d = out.back().data.data();
    for (size_t i = 0; i < n; ++i) {
      const Stored<T> v = Stored<T>(a[i]);
      std::memcpy(d + (i * width + c) * sizeof v, &v, sizeof v);
    }
  });
}

// fluid/ sections, written when the fluid is enabled; cell fields only when present.
void append_fluid_sections(const State& st, std::vector<Section>& out) {
  const FluidParams& f = st.params.fluid;
  const FluidState& fs = st.fluid;
  out.push_back(i32_scalar("fluid/enabled", f.enabled));
  const int32_t grid[3] = {f.nx, f.ny, f.nz};
  out.push_back(make_section("fluid/grid", DType::kI32, {3}, grid, 3));
  out.push_back(f64_scalar("fluid/eta", f.eta));
  out.push_back(f64_scalar("fluid/beta_f", f.beta_f));
  out.push_back(f64_scalar("fluid/k_c", f.k_c));
  out.push_back(f64_scalar("fluid/rho_f", f.rho_f));
  out.push_back(f64_scalar("fluid/phi_min", f.phi_min));
  out.push_back(f64_scalar("fluid/phi_max", f.phi_max));
  out.push_back(f64_scalar("fluid/p_top", f.p_top));
  out.push_back(f64_scalar("fluid/p_top_amp", f.p_top_amp));
  out.push_back(f64_scalar("fluid/p_top_freq", f.p_top_freq));
  const double grad[2] = {double(f.grad_x), double(f.grad_y)};
  out.push_back(make_section("fluid/gradient", DType::kF64, {2}, grad, 2));
  out.push_back(f64_scalar("fluid/tolerance", f.tolerance));
  out.push_back(i32_scalar("fluid/max_iter", f.max_iter));
  out.push_back(i32_scalar("fluid/n_dem", f.n_dem));
  const int32_t bc[2] = {f.side_bc_x, f.side_bc_y};
  out.push_back(make_section("fluid/side_bc", DType::kI32, {2}, bc, 2));
  out.push_back(i32_scalar("fluid/max_unconverged", f.max_unconverged));
  out.push_back(i32_scalar("fluid/fixed_porosity", f.fixed_porosity));
  out.push_back(i32_scalar("fluid/solver", f.solver));
  out.push_back(i32_scalar("fluid/unconverged", fs.unconverged));
  const uint64_t nz = uint64_t(f.nz), ny = uint64_t(f.ny), nx = uint64_t(f.nx);
  const size_t nc = size_t(nx * ny * nz);
  auto field = [&](const char* name, const std::vector<Real>& a) {
    if (a.empty()) return;
    require_size(name, a.size(), nc);
    std::vector<double> d(a.begin(), a.end());
    out.push_back(make_section(name, DType::kF64, {nz, ny, nx}, d.data(), nc));
  };
  field("fluid/pressure", fs.p);
  field("fluid/porosity", fs.phi);
  field("fluid/dphi_dt", fs.dphi_dt);
  field("fluid/permeability", fs.k);
  if (!fs.vx.empty()) {
    require_size("fluid.vy", fs.vy.size(), fs.vx.size());
    require_size("fluid.vz", fs.vz.size(), fs.vx.size());
    require_size("fluid/velocity", fs.vx.size(), nc);
    std::vector<double> d(3 * nc);
    for (size_t c = 0; c < nc; ++c) d[3 * c] = fs.vx[c], d[3 * c + 1] = fs.vy[c], d[3 * c + 2] = fs.vz[c];
    out.push_back(make_section("fluid/velocity", DType::kF64, {nz, ny, nx, 3}, d.data(), 3 * nc));
  }
  if (!fs.grain_fx.empty()) {
    require_size("fluid.grain_fx", fs.grain_fx.size(), st.grains.size());
    require_size("fluid.grain_fy", fs.grain_fy.size(), st.grains.size());
    require_size("fluid.grain_fz", fs.grain_fz.size(), st.grains.size());
    out.push_back(f64_rows3("fluid/grain_force", fs.grain_fx, fs.grain_fy, fs.grain_fz));
  }
  if (!fs.grain_load.empty()) {
    require_size("fluid.grain_load", fs.grain_load.size(), st.grains.size());
    out.push_back(f64_array("fluid/grain_load", fs.grain_load.data(), fs.grain_load.size()));
  }
}

// ---------------------------------------------------------------------------------------------
// Decoder (reader side): name -> section, with dtype/shape checks for the known sections.

class Decoder {
 public:
  Decoder(const std::string& path, const std::vector<Section>& sections) : path_(path) {
    for (const Section& s : sections) by_name_[s.name] = &s;
  }

  const Section* find(const std::string& name, bool required) const {
    auto it = by_name_.find(name);
    if (it == by_name_.end()) {
      if (required) input_error(path_, "required section '" + name + "' is missing");
      return nullptr;
    }
    return it->second;
  }

  // Checks dtype, ndim and the fixed dims (-1: any length).
  void expect(const Section& s, DType t, std::initializer_list<int64_t> shape) const {
    bool ok = s.dtype == t && s.ndim == shape.size();
    std::string want = std::string(dtype_name(t)) + " with shape [";
    int d = 0;
    for (int64_t e : shape) {
      if (d) want += ",";
      want += e < 0 ? std::string("n") : std::to_string(e);
      if (ok && e >= 0 && s.shape[d] != uint64_t(e)) ok = false;
      ++d;
    }
    want += "]";
    if (shape.size() == 0) want = std::string(dtype_name(t)) + " scalar (shape [])";
    if (!ok)
      section_error(path_, s.name,
                    std::string("has dtype ") + dtype_name(s.dtype) + " and shape " + shape_str(s.ndim, s.shape) +
                        ", expected " + want);
  }

  void count_must_be(const Section& s, uint64_t got, uint64_t want, const std::string& why) const {
    if (got != want)
      section_error(
          path_, s.name,
          "has " + std::to_string(got) + " entries/rows, but " + why + " (expected " + std::to_string(want) + ")");
  }

  template <class T>
  T raw_scalar(const Section& s) const {
    T v;
    std::memcpy(&v, s.data.data(), sizeof v);
    return v;
  }

  // Into a Real setting, or a double time (the clock's, in every build).
  template <class T>
  void f64(const std::string& name, T& out, bool required) const {
    static_assert(std::is_floating_point_v<T>, "an f64 scalar is read into a Real or a double");
    if (const Section* s = find(name, required)) {
      expect(*s, DType::kF64, {});
      out = T(raw_scalar<double>(*s));
    }
  }
  void i32(const std::string& name, int32_t& out, bool required) const {
    if (const Section* s = find(name, required)) {
      expect(*s, DType::kI32, {});
      out = raw_scalar<int32_t>(*s);
    }
  }
  void i64(const std::string& name, int64_t& out, bool required) const {
    if (const Section* s = find(name, required)) {
      expect(*s, DType::kI64, {});
      out = raw_scalar<int64_t>(*s);
    }
  }
  void u64(const std::string& name, uint64_t& out, bool required) const {
    if (const Section* s = find(name, required)) {
      expect(*s, DType::kU64, {});
      out = raw_scalar<uint64_t>(*s);
    }
  }
  void vec3(const std::string& name, Vec3& out, bool required) const {
    if (const Section* s = find(name, required)) {
      expect(*s, DType::kF64, {3});
      double d[3];
      std::memcpy(d, s->data.data(), sizeof d);
      out = Vec3{Real(d[0]), Real(d[1]), Real(d[2])};
    }
  }
  // [N,3] f64 -> three SoA vectors (left zero-filled of length n when the section is absent).
  void rows3(const std::string& name, uint64_t n, std::vector<Real>& a, std::vector<Real>& b, std::vector<Real>& c,
             bool required, const std::string& why) const {
    a.assign(n, Real(0));
    b.assign(n, Real(0));
    c.assign(n, Real(0));
    if (const Section* s = find(name, required)) {
      expect(*s, DType::kF64, {-1, 3});
      count_must_be(*s, s->shape[0], n, why);
      const unsigned char* p = s->data.data();
      for (uint64_t i = 0; i < n; ++i) {
        double d[3];
        std::memcpy(d, p + 24 * i, sizeof d);
        a[i] = Real(d[0]);
        b[i] = Real(d[1]);
        c[i] = Real(d[2]);
      }
    }
  }
  void reals(const Section& s, Real* out) const {
    const uint64_t n = s.count();
    for (uint64_t i = 0; i < n; ++i) {
      double d;
      std::memcpy(&d, s.data.data() + 8 * i, sizeof d);
      out[i] = Real(d);
    }
  }
  template <class T>
  void ints(const Section& s, std::vector<T>& out) const {
    out.resize(s.count());
    if (!out.empty()) std::memcpy(out.data(), s.data.data(), out.size() * sizeof(T));
  }

  const std::string& path() const { return path_; }

 private:
  std::string path_;
  std::map<std::string, const Section*> by_name_;
};

// The grain/ sections into g (resized to n, zero-filled), in table order: each section is found,
// its dtype, shape and row count checked at its first component. Absent optional ones stay zero.
void decode_grains(const Decoder& dec, GrainArrays& g, uint64_t n, const std::string& per_grain) {
  const Section* cur = nullptr;
  for_each_grain_field(g, [&](const GrainFieldInfo& f, auto& a) {
    using T = typename std::decay_t<decltype(a)>::value_type;
    const size_t width = grain_row_width(f), c = f.comp > 0 ? size_t(f.comp) : 0;
    if (f.comp <= 0) {
      cur = dec.find(f.section, f.file == GrainFile::Required);
      if (!cur) return;
      if (f.comp < 0)
        dec.expect(*cur, stored_dtype<T>(), {-1});
      else
        dec.expect(*cur, stored_dtype<T>(), {-1, int64_t(width)});
      dec.count_must_be(*cur, cur->shape[0], n, per_grain);
    }
    if (!cur) return;
    const unsigned char* d = cur->data.data();
    for (uint64_t i = 0; i < n; ++i) {
      Stored<T> v;
      std::memcpy(&v, d + (size_t(i) * width + c) * sizeof v, sizeof v);
      a[i] = T(v);
    }
  });
}

// The optional fluid/ sections (docs/format.md "Pore-pressure grid"). Absent: fluid disabled.
void decode_fluid(const Decoder& dec, State& st, uint64_t n_grains) {
  FluidParams& f = st.params.fluid;
  const std::string& path = dec.path();
  dec.i32("fluid/enabled", f.enabled, false);
  // Without fluid/enabled the fluid is off, and the grid and its fields would be dropped unread.
  if (!dec.find("fluid/enabled", false))
    for (const char* name : {"fluid/grid", "fluid/pressure", "fluid/porosity"})
      if (dec.find(name, false))
        input_error(path, std::string("section 'fluid/enabled' is missing, but the file holds '") + name +
                              "' (add fluid/enabled: 1 runs the fluid, 0 leaves it off)");
  if (const Section* s = dec.find("fluid/grid", f.enabled != 0)) {
    dec.expect(*s, DType::kI32, {3});
    int32_t v[3];
    std::memcpy(v, s->data.data(), sizeof v);
    f.nx = v[0], f.ny = v[1], f.nz = v[2];
  }
  dec.f64("fluid/eta", f.eta, false);
  dec.f64("fluid/beta_f", f.beta_f, false);
  dec.f64("fluid/k_c", f.k_c, false);
  dec.f64("fluid/rho_f", f.rho_f, false);
  dec.f64("fluid/phi_min", f.phi_min, false);
  dec.f64("fluid/phi_max", f.phi_max, false);
  dec.f64("fluid/p_top", f.p_top, false);
  dec.f64("fluid/p_top_amp", f.p_top_amp, false);
  dec.f64("fluid/p_top_freq", f.p_top_freq, false);
  if (const Section* s = dec.find("fluid/gradient", false)) {
    dec.expect(*s, DType::kF64, {2});
    double v[2];
    std::memcpy(v, s->data.data(), sizeof v);
    f.grad_x = Real(v[0]), f.grad_y = Real(v[1]);
  }
  dec.f64("fluid/tolerance", f.tolerance, false);
  dec.i32("fluid/max_iter", f.max_iter, false);
  dec.i32("fluid/n_dem", f.n_dem, false);
  if (const Section* s = dec.find("fluid/side_bc", false)) {
    dec.expect(*s, DType::kI32, {2});
    int32_t v[2];
    std::memcpy(v, s->data.data(), sizeof v);
    f.side_bc_x = v[0], f.side_bc_y = v[1];
  }
  dec.i32("fluid/max_unconverged", f.max_unconverged, false);
  dec.i32("fluid/fixed_porosity", f.fixed_porosity, false);
  f.solver = int32_t(FluidSolver::kJacobi);  // absent (files before the section existed): Jacobi
  dec.i32("fluid/solver", f.solver, false);
  dec.i32("fluid/unconverged", st.fluid.unconverged, false);

  // Per-grain fields (with or without the cell fields).
  if (dec.find("fluid/grain_force", false))
    dec.rows3("fluid/grain_force", n_grains, st.fluid.grain_fx, st.fluid.grain_fy, st.fluid.grain_fz, false,
              "'grains/x' has " + std::to_string(n_grains) + " rows (one per grain)");
  if (const Section* s = dec.find("fluid/grain_load", false)) {  // derived, but checked like any value
    dec.expect(*s, DType::kF64, {-1});
    dec.count_must_be(*s, s->shape[0], n_grains,
                      "'grains/x' has " + std::to_string(n_grains) + " rows (one per grain)");
    st.fluid.grain_load.resize(size_t(n_grains));
    dec.reals(*s, st.fluid.grain_load.data());
  }
  const char* fields[] = {"fluid/pressure", "fluid/porosity", "fluid/dphi_dt", "fluid/permeability", "fluid/velocity"};
  bool any = false;
  for (const char* name : fields) any = any || dec.find(name, false);
  if (!any) return;
  if (f.nx <= 0 || f.ny <= 0 || f.nz <= 0)
    input_error(path, "fluid cell fields are present but 'fluid/grid' is missing or not positive");
  const int64_t nz = f.nz, ny = f.ny, nx = f.nx;
  const size_t nc = size_t(nx) * size_t(ny) * size_t(nz);
  std::vector<Real>* dst[] = {&st.fluid.p, &st.fluid.phi, &st.fluid.dphi_dt, &st.fluid.k};
  for (int q = 0; q < 4; ++q) {
    if (const Section* s = dec.find(fields[q], false)) {
      dec.expect(*s, DType::kF64, {nz, ny, nx});
      dst[q]->resize(nc);
      dec.reals(*s, dst[q]->data());
    }
  }
  if (dec.find("fluid/velocity", false)) {
    const Section* s = dec.find("fluid/velocity", false);
    dec.expect(*s, DType::kF64, {nz, ny, nx, 3});
    std::vector<Real> all(3 * nc);
    dec.reals(*s, all.data());
    st.fluid.vx.resize(nc), st.fluid.vy.resize(nc), st.fluid.vz.resize(nc);
    for (size_t c = 0; c < nc; ++c)
      st.fluid.vx[c] = all[3 * c], st.fluid.vy[c] = all[3 * c + 1], st.fluid.vz[c] = all[3 * c + 2];
  }
}

// meta/ and time/: the run's name and seed, and where it stands in time (s).
void decode_meta_and_time(const Decoder& dec, State& st) {
  if (const Section* s = dec.find("meta/name", false)) {
    dec.expect(*s, DType::kU8, {-1});
    st.name.assign(reinterpret_cast<const char*>(s->data.data()), s->data.size());
  }
  dec.u64("meta/seed", st.seed, false);

  dec.f64("time/t", st.time.t, false);
  dec.f64("time/t_end", st.time.t_end, true);
  dec.f64("time/file_dt", st.time.file_dt, true);
  dec.i64("time/step", st.time.step, false);
  dec.i64("time/file_index", st.time.file_index, false);
  dec.f64("time/dt_eps", st.time.dt_eps, false);
}

// params/, material/, domain/ and gravity: the step, the grain material and the box.
void decode_params(const Decoder& dec, SimParams& p) {
  dec.f64("params/dt", p.dt, false);
  dec.i32("params/max_contacts", p.max_contacts, false);
  dec.f64("material/E", p.material.E, true);
  dec.f64("material/mu", p.material.mu, true);
  dec.f64("material/rho_s", p.material.rho_s, true);
  dec.f64("material/gamma_n", p.material.gamma_n, false);
  dec.vec3("domain/origin", p.domain.origin, true);
  dec.vec3("domain/length", p.domain.length, true);
  if (const Section* s = dec.find("domain/periodic", false)) {
    dec.expect(*s, DType::kI32, {2});
    int32_t v[2];
    std::memcpy(v, s->data.data(), sizeof v);
    p.domain.periodic_x = v[0];
    p.domain.periodic_y = v[1];
  }
  dec.vec3("gravity", p.gravity, false);
}

// walls/: the bottom wall and the top wall's mode and load.
void decode_walls(const Decoder& dec, SimParams& p) {
  dec.i32("walls/bottom", p.bottom_wall, false);
  dec.i32("walls/top/mode", p.top.mode, false);
  dec.f64("walls/top/z", p.top.z, false);
  dec.f64("walls/top/vz", p.top.vz, false);
  dec.f64("walls/top/mass", p.top.mass, false);
  dec.f64("walls/top/force", p.top.force, false);
  dec.f64("walls/top/sigma0", p.top.sigma0, false);
  dec.f64("walls/top/sigma_amp", p.top.sigma_amp, false);
  dec.f64("walls/top/sigma_freq", p.top.sigma_freq, false);
  dec.f64("walls/top/velocity", p.top.velocity, false);
  // walls/top/mu: the wall's own Coulomb coefficient; absent, the wall has the grains' material/mu.
  p.top.own_mu = dec.find("walls/top/mu", false) ? 1 : 0;
  dec.f64("walls/top/mu", p.top.mu, false);
}

// profile/y and profile/vx: the imposed velocity profile, both or neither, of equal length.
void decode_profile(const Decoder& dec, SimParams& p) {
  const std::string& path = dec.path();
  const Section* sy = dec.find("profile/y", false);
  const Section* sv = dec.find("profile/vx", false);
  if (sy && !sv) input_error(path, "section 'profile/y' is present but 'profile/vx' is missing");
  if (sv && !sy) input_error(path, "section 'profile/vx' is present but 'profile/y' is missing");
  p.profile.n = 0;
  if (!sy) return;
  dec.expect(*sy, DType::kF64, {-1});
  dec.expect(*sv, DType::kF64, {-1});
  dec.count_must_be(*sv, sv->shape[0], sy->shape[0], "'profile/y' has " + std::to_string(sy->shape[0]));
  if (sy->shape[0] > uint64_t(kMaxProfilePoints))
    section_error(path, "profile/y",
                  "has " + std::to_string(sy->shape[0]) + " points, more than the " +
                      std::to_string(kMaxProfilePoints) + " supported (kMaxProfilePoints)");
  p.profile.n = int32_t(sy->shape[0]);
  dec.reals(*sy, p.profile.y);
  dec.reals(*sv, p.profile.vx);
}

// stop/: the consolidation stop criterion.
void decode_stop(const Decoder& dec, StopCriterion& stop) {
  dec.i32("stop/enabled", stop.enabled, false);
  dec.f64("stop/rate", stop.rate, false);
  dec.f64("stop/hold_time", stop.hold_time, false);
  dec.f64("stop/below_since", stop.below_since, false);
}

// The grain count: the rows of grains/x, which every per-grain section must match.
uint64_t decode_grain_count(const Decoder& dec) {
  const Section* sx = dec.find("grains/x", true);
  dec.expect(*sx, DType::kF64, {-1, 3});
  const uint64_t n = sx->shape[0];
  if (n > uint64_t(kWallPartnerBase))
    section_error(dec.path(), "grains/x",
                  "holds " + std::to_string(n) + " grains, more than the " + std::to_string(kWallPartnerBase) +
                      " that grain ids (u32) allow");
  return n;
}

// history/: the contact history in CSR form (n + 1 offsets, one partner and one delta_t row per
// contact); all three sections or none. h is cleared for n grains first.
void decode_history(const Decoder& dec, ContactHistory& h, uint64_t n, const std::string& per_grain) {
  const std::string& path = dec.path();
  h.clear_for(size_t(n));
  const Section* so = dec.find("history/offset", false);
  const Section* sp = dec.find("history/partner", false);
  const Section* sd = dec.find("history/delta_t", false);
  if (!so && (sp || sd))
    input_error(path, std::string("section '") + (sp ? "history/partner" : "history/delta_t") +
                          "' is present but 'history/offset' is missing");
  if (!so) return;
  dec.expect(*so, DType::kU64, {-1});
  dec.count_must_be(*so, so->shape[0], n + 1, per_grain + ", and the offsets need one more");
  if (!sp) input_error(path, "section 'history/offset' is present but 'history/partner' is missing");
  if (!sd) input_error(path, "section 'history/offset' is present but 'history/delta_t' is missing");
  dec.expect(*sp, DType::kU32, {-1});
  const uint64_t m = sp->shape[0];
  dec.ints(*so, h.offset);
  dec.ints(*sp, h.partner);
  dec.rows3("history/delta_t", m, h.dx, h.dy, h.dz, true,
            "'history/partner' has " + std::to_string(m) + " entries (one per contact)");
}

// The sections into a State. The checks run in this order, and the first failing one is the error
// reported, so the order is part of the behaviour (the tests compare which error comes first).
State decode_state(const std::string& path, const std::vector<Section>& sections) {
  Decoder dec(path, sections);
  State st;
  decode_meta_and_time(dec, st);
  decode_params(dec, st.params);
  decode_walls(dec, st.params);
  decode_profile(dec, st.params);
  decode_stop(dec, st.stop);
  const uint64_t n = decode_grain_count(dec);
  st.grains.resize(size_t(n));
  const std::string per_grain = "'grains/x' has " + std::to_string(n) + " rows (one per grain)";
  decode_grains(dec, st.grains, n, per_grain);
  decode_history(dec, st.history, n, per_grain);
  decode_fluid(dec, st, n);
  return st;
}

// ---------------------------------------------------------------------------------------------
// Section reader: the file front to back, keeping the offset for the error messages.

struct FileReader {
  const std::string& path;
  std::FILE* f;
  uint64_t size;     // of the file, bytes
  uint64_t pos = 0;  // bytes read so far

  uint64_t left() const { return size - pos; }

  // Reads nbytes, in chunks of at most 1 GiB; what names the part for the error when the file
  // ends early or the read fails.
  void read_exact(void* dst, uint64_t nbytes, const std::string& what) {
    unsigned char* d = static_cast<unsigned char*>(dst);
    while (nbytes > 0) {
      const size_t chunk = nbytes > (uint64_t(1) << 30) ? (size_t(1) << 30) : size_t(nbytes);
      const size_t got = std::fread(d, 1, chunk, f);
      if (got != chunk) {
        if (std::ferror(f)) input_error(path, "read error while reading " + what + " (" + std::strerror(errno) + ")");
        input_error(path, "truncated: the file ended while reading " + what);
      }
      d += got;
      nbytes -= got;
      pos += got;
    }
  }
};

// Opens path for reading; size gets its length in bytes. A directory, FIFO or device is an input
// error. The open does not block (a FIFO without a writer would wait for one forever), and the
// type is checked on the opened file, not on the name.
File open_regular_file(const std::string& path, uint64_t& size) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) input_error(path, std::string("cannot open the file (") + std::strerror(errno) + ")");
  struct stat sb;
  if (fstat(fd, &sb) != 0) {
    const int err = errno;
    ::close(fd);
    input_error(path, std::string("cannot stat the file (") + std::strerror(err) + ")");
  }
  if (!S_ISREG(sb.st_mode)) {
    ::close(fd);
    input_error(path, "not a regular file (a directory, FIFO or device): give a tillsim .bin file");
  }
  (void)fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) & ~O_NONBLOCK);
  File f(fdopen(fd, "rb"));
  if (!f) {
    const int err = errno;
    ::close(fd);
    input_error(path, std::string("cannot open the file (") + std::strerror(err) + ")");
  }
  size = uint64_t(sb.st_size);
  return f;
}

// The file header as read: the version and section count, and the raw bytes (the table CRC).
struct FileHeader {
  uint32_t version = 0;
  uint32_t n_sections = 0;
  unsigned char bytes[kFileHeaderBytes] = {};
};

std::string readable_versions() {
  return kFormatMinVersion == kFormatVersion
             ? "version " + std::to_string(kFormatVersion)
             : "versions " + std::to_string(kFormatMinVersion) + " to " + std::to_string(kFormatVersion);
}

// The file header: magic bytes, a version this build reads, and the section count.
// The magic is checked before the length, so a short file of another kind is "not a tillsim file".
FileHeader read_file_header(FileReader& r) {
  FileHeader h;
  unsigned char* hdr = h.bytes;
  const size_t head = size_t(std::min<uint64_t>(r.size, kFileHeaderBytes));
  r.read_exact(hdr, head, "the file header");
  if (head < 8 || std::memcmp(hdr, kFormatMagic, 8) != 0)
    input_error(r.path, "not a tillsim file (it does not start with the magic bytes \"TILLSIM\\0\")");
  if (head < kFileHeaderBytes)
    input_error(r.path, "truncated: the file ends inside its " + std::to_string(kFileHeaderBytes) + "-byte header (" +
                            std::to_string(r.size) + " bytes)");
  h.version = get_le32(hdr + 8);
  h.n_sections = get_le32(hdr + 12);
  if (h.version < kFormatMinVersion || h.version > kFormatVersion)
    input_error(r.path, "unsupported format version " + std::to_string(h.version) + " (this build of tillsim reads " +
                            readable_versions() + ")");
  return h;
}

// Version 2: walks the section headers (seeking over the payloads) and compares their CRC with the
// stored one before any of them is interpreted, so that a damaged name, dtype, shape or length is
// reported as such. A table that runs past the end of the file is left to the main pass, which
// names the truncated part. The file is left positioned after the file header.
void check_section_table(FileReader& r, const FileHeader& h) {
  uint32_t crc = table_crc_start(h.bytes);
  uint64_t pos = kFileHeaderBytes;
  uint32_t k = 0;
  for (; k < h.n_sections; ++k) {
    unsigned char sh[kSectionHeaderBytes];
    if (r.size - pos < kSectionHeaderBytes || fseeko(r.f, off_t(pos), SEEK_SET) != 0 ||
        std::fread(sh, 1, kSectionHeaderBytes, r.f) != kSectionHeaderBytes)
      break;
    crc = crc_of(sh, kSectionHeaderBytes, crc);
    const uint64_t len = get_le64(sh + 88);
    const uint64_t padded = len + (8 - len % 8) % 8;
    pos += kSectionHeaderBytes;
    if (padded < len || r.size - pos < padded) break;
    pos += padded;
  }
  const uint32_t stored = get_le32(h.bytes + kTableCrcOffset);
  if (k == h.n_sections && crc != stored)
    input_error(r.path, "section table checksum mismatch (stored CRC32 " + hex32(stored) + ", computed " + hex32(crc) +
                            "): a section name, dtype, shape or length is damaged");
  if (fseeko(r.f, off_t(kFileHeaderBytes), SEEK_SET) != 0)
    input_error(r.path, std::string("cannot seek in the file (") + std::strerror(errno) + ")");
}

// The name field of a section header: NUL-padded ASCII, at least one NUL, zeros after it.
std::string section_header_name(const unsigned char* sh, const std::string& path, const std::string& which) {
  size_t len = 0;
  while (len < kSectionNameBytes && sh[len] != 0) ++len;
  bool name_ok = len > 0 && len < kSectionNameBytes;
  for (size_t i = len; name_ok && i < kSectionNameBytes; ++i) name_ok = sh[i] == 0;
  std::string name(reinterpret_cast<const char*>(sh), len);
  name_ok = name_ok && valid_section_name(name);
  if (!name_ok)
    input_error(path, which + " has an invalid name (expected 1..47 printable ASCII characters, NUL-padded)");
  return name;
}

// dtype, ndim and shape of a section header into s (named already); returns the payload length
// in bytes after checking it against dtype and shape, overflow included.
uint64_t section_header_layout(const unsigned char* sh, const std::string& path, Section& s) {
  const std::string& name = s.name;
  const uint8_t code = sh[48];
  s.ndim = sh[49];
  for (int d = 0; d < kMaxSectionDims; ++d) s.shape[d] = get_le64(sh + 56 + 8 * d);
  const uint64_t nbytes = get_le64(sh + 88);
  if (!valid_dtype(code)) section_error(path, name, "unknown dtype code " + std::to_string(code) + " (known: 1..7)");
  s.dtype = DType(code);
  if (s.ndim > kMaxSectionDims)
    section_error(path, name,
                  "has ndim " + std::to_string(s.ndim) + " (at most " + std::to_string(kMaxSectionDims) + ")");
  uint64_t count = 1;
  bool overflow = false;
  for (int d = 0; d < kMaxSectionDims; ++d) {
    if (d >= s.ndim) {
      if (s.shape[d] != 0)
        section_error(path, name,
                      "shape entry " + std::to_string(d) + " is " + std::to_string(s.shape[d]) + " but ndim is " +
                          std::to_string(s.ndim) + " (unused entries must be 0)");
      continue;
    }
    if (s.shape[d] != 0 && count > std::numeric_limits<uint64_t>::max() / s.shape[d]) overflow = true;
    count *= s.shape[d];
  }
  const uint64_t isz = dtype_size(s.dtype);
  if (overflow || count > std::numeric_limits<uint64_t>::max() / isz || count * isz != nbytes)
    section_error(path, name,
                  "byte length " + std::to_string(nbytes) + " does not match dtype " + dtype_name(s.dtype) +
                      " and shape " + shape_str(s.ndim, s.shape));
  return nbytes;
}

// The payload of s (nbytes), its padding to 8 bytes (zero, checked from version 2 on) and the CRC32
// check against crc. The length is checked against the file size before anything is allocated.
void read_section_payload(FileReader& r, Section& s, uint64_t nbytes, uint32_t crc, uint32_t version) {
  const std::string& name = s.name;
  const uint64_t pad = (8 - nbytes % 8) % 8;
  if (r.left() < nbytes || r.left() - nbytes < pad)
    input_error(r.path, "truncated: section '" + name + "' needs " + std::to_string(nbytes) + " payload bytes (+" +
                            std::to_string(pad) + " padding) at offset " + std::to_string(r.pos) +
                            ", but the file has only " + std::to_string(r.size) + " bytes");
  s.data.resize(size_t(nbytes));
  r.read_exact(s.data.data(), nbytes, "the payload of section '" + name + "'");
  unsigned char padbuf[8] = {};
  r.read_exact(padbuf, pad, "the padding of section '" + name + "'");
  if (version >= 2)
    for (uint64_t i = 0; i < pad; ++i)
      if (padbuf[i] != 0)
        section_error(r.path, name, "padding byte " + std::to_string(i) + " is not zero: the file is damaged");
  const uint32_t got = crc_of(s.data.data(), s.data.size());
  if (got != crc)
    section_error(
        r.path, name,
        "checksum mismatch (stored CRC32 " + hex32(crc) + ", computed " + hex32(got) + "): the file is damaged");
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Section I/O

std::vector<Section> read_sections(const std::string& path) {
  uint64_t size = 0;
  const File f = open_regular_file(path, size);
  FileReader r{path, f.get(), size};
  const FileHeader h = read_file_header(r);
  const uint32_t n_sections = h.n_sections;
  if (h.version >= 2) check_section_table(r, h);

  std::vector<Section> out;
  std::set<std::string> seen;
  std::string prev;
  for (uint32_t k = 0; k < n_sections; ++k) {
    const std::string which = "section " + std::to_string(k + 1) + " of " + std::to_string(n_sections);
    if (r.left() < kSectionHeaderBytes)
      input_error(path, "truncated: the file ends inside the header of " + which +
                            (k ? " (after section '" + prev + "')" : std::string(" (the first section)")));
    unsigned char sh[kSectionHeaderBytes];
    r.read_exact(sh, kSectionHeaderBytes, "the header of " + which);
    Section s;
    s.name = section_header_name(sh, path, which);
    if (!seen.insert(s.name).second) section_error(path, s.name, "appears twice");
    const uint64_t nbytes = section_header_layout(sh, path, s);
    read_section_payload(r, s, nbytes, get_le32(sh + 52), h.version);
    prev = s.name;
    out.push_back(std::move(s));
  }
  if (r.pos != size)
    input_error(path, std::to_string(size - r.pos) + " unexpected bytes after the last of the " +
                          std::to_string(n_sections) + " sections (damaged header or appended data)");
  return out;
}

void write_sections(const std::vector<Section>& sections, const std::string& path) {
  // Check the sections first: a malformed one is a programming error, never a half-written file.
  for (const Section& s : sections) {
    if (!valid_section_name(s.name)) throw RunError(path + ": cannot write: invalid section name '" + s.name + "'");
    if (!valid_dtype(uint8_t(s.dtype)) || s.ndim > kMaxSectionDims || s.count() * dtype_size(s.dtype) != s.data.size())
      throw RunError(path + ": cannot write: section '" + s.name + "' has inconsistent dtype/shape/data");
  }
  if (sections.size() > std::numeric_limits<uint32_t>::max())
    throw RunError(path + ": cannot write: too many sections");

  std::vector<SectionHeader> table;
  table.reserve(sections.size());
  for (const Section& s : sections) table.push_back(header_of(s));
  AtomicFile f(path);
  const auto hdr = encode_file_header(table);
  f.write(hdr.data(), hdr.size());
  static const unsigned char zeros[8] = {};
  for (size_t k = 0; k < sections.size(); ++k) {
    const auto sh = encode_section_header(table[k]);
    f.write(sh.data(), sh.size());
    f.write(sections[k].data.data(), sections[k].data.size());
    f.write(zeros, section_padding(table[k].bytes));
  }
  f.commit();
}

// ---------------------------------------------------------------------------------------------
// State <-> sections

std::vector<Section> state_to_sections(const State& st) {
  const SimParams& p = st.params;
  const GrainArrays& g = st.grains;
  const ContactHistory& h = st.history;
  const size_t n = g.size();
  for_each_grain_field(g, [n](const GrainFieldInfo& f, const auto& a) {
    require_size((std::string("grains.") + f.member).c_str(), a.size(), n);
  });
  require_size("history.offset", h.offset.size(), n + 1);
  const size_t m = h.partner.size();
  require_size("history.dx", h.dx.size(), m);
  require_size("history.dy", h.dy.size(), m);
  require_size("history.dz", h.dz.size(), m);
  if (p.profile.n < 0 || p.profile.n > kMaxProfilePoints)
    throw RunError("write_state: internal error: profile has " + std::to_string(p.profile.n) + " points");

  std::vector<Section> out;
  out.push_back(make_section("meta/name", DType::kU8, {st.name.size()}, st.name.data(), st.name.size()));
  out.push_back(u64_scalar("meta/seed", st.seed));
  out.push_back(f64_scalar("time/t", st.time.t));
  out.push_back(f64_scalar("time/t_end", st.time.t_end));
  out.push_back(f64_scalar("time/file_dt", st.time.file_dt));
  out.push_back(i64_scalar("time/step", st.time.step));
  out.push_back(i64_scalar("time/file_index", st.time.file_index));
  out.push_back(f64_scalar("time/dt_eps", st.time.dt_eps));
  out.push_back(f64_scalar("params/dt", p.dt));
  out.push_back(i32_scalar("params/max_contacts", p.max_contacts));
  out.push_back(f64_scalar("material/E", p.material.E));
  out.push_back(f64_scalar("material/mu", p.material.mu));
  out.push_back(f64_scalar("material/rho_s", p.material.rho_s));
  out.push_back(f64_scalar("material/gamma_n", p.material.gamma_n));
  out.push_back(f64_vec3("domain/origin", p.domain.origin));
  out.push_back(f64_vec3("domain/length", p.domain.length));
  const int32_t per[2] = {p.domain.periodic_x, p.domain.periodic_y};
  out.push_back(make_section("domain/periodic", DType::kI32, {2}, per, 2));
  out.push_back(f64_vec3("gravity", p.gravity));
  out.push_back(i32_scalar("walls/bottom", p.bottom_wall));
  out.push_back(i32_scalar("walls/top/mode", p.top.mode));
  out.push_back(f64_scalar("walls/top/z", p.top.z));
  out.push_back(f64_scalar("walls/top/vz", p.top.vz));
  out.push_back(f64_scalar("walls/top/mass", p.top.mass));
  out.push_back(f64_scalar("walls/top/force", p.top.force));
  out.push_back(f64_scalar("walls/top/sigma0", p.top.sigma0));
  out.push_back(f64_scalar("walls/top/sigma_amp", p.top.sigma_amp));
  out.push_back(f64_scalar("walls/top/sigma_freq", p.top.sigma_freq));
  out.push_back(f64_scalar("walls/top/velocity", p.top.velocity));
  if (p.top.own_mu) out.push_back(f64_scalar("walls/top/mu", p.top.mu));
  out.push_back(f64_array("profile/y", p.profile.y, size_t(p.profile.n)));
  out.push_back(f64_array("profile/vx", p.profile.vx, size_t(p.profile.n)));
  out.push_back(i32_scalar("stop/enabled", st.stop.enabled));
  out.push_back(f64_scalar("stop/rate", st.stop.rate));
  out.push_back(f64_scalar("stop/hold_time", st.stop.hold_time));
  out.push_back(f64_scalar("stop/below_since", st.stop.below_since));
  append_grain_sections(g, out);
  out.push_back(make_section("history/offset", DType::kU64, {n + 1}, h.offset.data(), n + 1));
  out.push_back(make_section("history/partner", DType::kU32, {m}, h.partner.data(), m));
  out.push_back(f64_rows3("history/delta_t", h.dx, h.dy, h.dz));
  if (p.fluid.enabled) append_fluid_sections(st, out);
  return out;
}

State state_with_every_section() {
  State s;
  s.grains.resize(1);
  s.history.clear_for(1);
  s.history.partner = {kWallPartnerBase};
  s.history.dx = s.history.dy = s.history.dz = {Real(0)};
  s.history.offset[1] = 1;
  s.params.top.own_mu = 1;
  s.params.fluid.enabled = 1;
  s.params.fluid.nx = s.params.fluid.ny = s.params.fluid.nz = 1;
  FluidState& f = s.fluid;
  for (auto* a :
       {&f.p, &f.phi, &f.dphi_dt, &f.k, &f.vx, &f.vy, &f.vz, &f.grain_fx, &f.grain_fy, &f.grain_fz, &f.grain_load})
    a->assign(1, Real(0));
  return s;
}

void warn_near_miss_sections(const std::string& path, const std::vector<Section>& sections, std::ostream& warnings) {
  static const std::vector<std::string> known = [] {
    std::vector<std::string> names;
    for (const Section& s : state_to_sections(state_with_every_section())) names.push_back(s.name);
    return names;
  }();
  for (const Section& s : sections) {
    const std::string near = near_miss_section_name(s.name, known);
    if (!near.empty())
      warnings << path << ": warning: section '" << s.name << "' is unknown and was skipped; it is one character "
               << "away from '" << near << "' (a misspelt or damaged name?)\n";
  }
}

State decode_sections(const std::string& path, const std::vector<Section>& sections) {
  return decode_state(path, sections);
}

State read_state_unvalidated(const std::string& path, std::ostream& warnings) {
  const std::vector<Section> sections = read_sections(path);
  warn_near_miss_sections(path, sections, warnings);
  return decode_state(path, sections);
}

State read_state_unvalidated(const std::string& path) { return read_state_unvalidated(path, std::cerr); }

State read_state(const std::string& path, std::ostream& warnings) {
  State s = read_state_unvalidated(path, warnings);
  validate_state(s, path);
  return s;
}

State read_state(const std::string& path) { return read_state(path, std::cerr); }

void write_state(const State& s, const std::string& path) { write_sections(state_to_sections(s), path); }

}  // namespace tillsim
