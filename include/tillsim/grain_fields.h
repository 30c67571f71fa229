// The one table of per-grain fields. Storage (GrainArrays, GrainView, GrainStorage), the CUDA
// device buffers and cell-sort reorder, the file format's grain sections, validation, the schema
// command and the test comparators all expand it, so a new per-grain field is one line here plus
// its physics (and python/tillsim/format.py when it is stored; python/tests/test_schema.py checks).
//
// X(member, view, T, unit, section, comp, file, sort, check, quantity):
//   member   GrainArrays member (id order); backend-only fields have no GrainArrays member
//   view     GrainView member (slot order)
//   T        element type in memory: Real (stored as f64 in files) or uint32_t (u32)
//   unit     SI unit ("" for dimensionless or bit sets)
//   section  file section ("" when not stored)
//   comp     -1: a 1-D section of shape (n); 0, 1, 2: the column of an (n,3) section
//   file     Required / Optional in files, or NotStored
//   sort     Moved: the cell sort gathers it into the new slot order (double-buffered on CUDA);
//            Stay: rewritten by the contact stage after a sort, so CUDA keeps one buffer
//   check    validation rule: Finite, Positive (finite and > 0) or Any (no simple rule)
//   quantity what validation messages and the schema call it
//
// The order is the order of the file's sections and of the validation checks (the first problem
// found is the one reported), so keep a section's components on consecutive lines.
#pragma once
#include <cstddef>
#include <cstdint>

#include "tillsim/real.h"

// clang-format off
// Fields of the state (GrainArrays, files).
#define TILLSIM_GRAIN_STATE_FIELDS(X)                                                                        \
  X(x, x, Real, "m", "grains/x", 0, Required, Moved, Finite, "position")                                     \
  X(y, y, Real, "m", "grains/x", 1, Required, Moved, Finite, "position")                                     \
  X(z, z, Real, "m", "grains/x", 2, Required, Moved, Finite, "position")                                     \
  X(radius, r, Real, "m", "grains/radius", -1, Required, Moved, Positive, "radius")                          \
  X(vx, vx, Real, "m/s", "grains/velocity", 0, Optional, Moved, Finite, "velocity")                          \
  X(vy, vy, Real, "m/s", "grains/velocity", 1, Optional, Moved, Finite, "velocity")                          \
  X(vz, vz, Real, "m/s", "grains/velocity", 2, Optional, Moved, Finite, "velocity")                          \
  X(wx, wx, Real, "rad/s", "grains/angular_velocity", 0, Optional, Moved, Finite, "angular velocity")        \
  X(wy, wy, Real, "rad/s", "grains/angular_velocity", 1, Optional, Moved, Finite, "angular velocity")        \
  X(wz, wz, Real, "rad/s", "grains/angular_velocity", 2, Optional, Moved, Finite, "angular velocity")        \
  X(ax, ax, Real, "rad", "grains/angular_position", 0, Optional, Moved, Finite, "angular position")          \
  X(ay, ay, Real, "rad", "grains/angular_position", 1, Optional, Moved, Finite, "angular position")          \
  X(az, az, Real, "rad", "grains/angular_position", 2, Optional, Moved, Finite, "angular position")          \
  X(fx, fx, Real, "N", "grains/force", 0, Optional, Stay, Finite, "force")                                   \
  X(fy, fy, Real, "N", "grains/force", 1, Optional, Stay, Finite, "force")                                   \
  X(fz, fz, Real, "N", "grains/force", 2, Optional, Stay, Finite, "force")                                   \
  X(tx, tx, Real, "N m", "grains/torque", 0, Optional, Stay, Finite, "torque")                               \
  X(ty, ty, Real, "N m", "grains/torque", 1, Optional, Stay, Finite, "torque")                               \
  X(tz, tz, Real, "N m", "grains/torque", 2, Optional, Stay, Finite, "torque")                               \
  X(flags, flags, uint32_t, "", "grains/flags", -1, Optional, Moved, Any, "GrainFlag bits")                  \
  X(n_contacts, n_contacts, uint32_t, "", "grains/n_contacts", -1, Optional, Stay, Any, "contacts at the last step")

// Fields only a backend holds (slot order bookkeeping and per-step scratch).
#define TILLSIM_GRAIN_BACKEND_FIELDS(X)                                                                      \
  X(id, id, uint32_t, "", "", -1, NotStored, Moved, Any, "original id of the grain in this slot")            \
  X(wall_fz, wall_fz, Real, "N", "", -1, NotStored, Stay, Any, "z-force on the top wall")                    \
  X(h_col, h_col, uint32_t, "", "", -1, NotStored, Moved, Any, "history column of the grain in this slot")

#define TILLSIM_GRAIN_FIELDS(X) TILLSIM_GRAIN_STATE_FIELDS(X) TILLSIM_GRAIN_BACKEND_FIELDS(X)
// clang-format on

namespace tillsim {

enum class GrainFile : uint8_t { Required, Optional, NotStored };
enum class GrainSort : uint8_t { Moved, Stay };
enum class GrainCheck : uint8_t { Any, Finite, Positive };

// Buffers a backend that double-buffers the sort keeps of a field: two for a moved one.
constexpr int grain_buffer_sets(GrainSort s) { return s == GrainSort::Moved ? 2 : 1; }

// The file dtype of a memory type: Real is always stored as float64.
template <class T>
constexpr const char* grain_file_dtype();
template <>
constexpr const char* grain_file_dtype<Real>() {
  return "f64";
}
template <>
constexpr const char* grain_file_dtype<uint32_t>() {
  return "u32";
}

struct GrainFieldInfo {
  const char* member;
  const char* view;
  const char* dtype;  // file dtype: "f64" or "u32"
  size_t bytes;       // in memory, per grain
  const char* unit;
  const char* section;
  int comp;
  GrainFile file;
  GrainSort sort;
  GrainCheck check;
  const char* quantity;
};

#define TILLSIM_GRAIN_FIELD_INFO(m, v, T, unit, sec, comp, file, sort, check, what)    \
  GrainFieldInfo{#m,  #v,   grain_file_dtype<T>(), sizeof(T),       unit,              \
                 sec, comp, GrainFile::file,       GrainSort::sort, GrainCheck::check, \
                 what},
inline constexpr GrainFieldInfo kGrainFields[] = {TILLSIM_GRAIN_FIELDS(TILLSIM_GRAIN_FIELD_INFO)};
#undef TILLSIM_GRAIN_FIELD_INFO
inline constexpr size_t kGrainFieldCount = sizeof(kGrainFields) / sizeof(kGrainFields[0]);

#define TILLSIM_GRAIN_FIELD_ONE(...) +1
inline constexpr size_t kGrainStateFieldCount = 0 TILLSIM_GRAIN_STATE_FIELDS(TILLSIM_GRAIN_FIELD_ONE);
#undef TILLSIM_GRAIN_FIELD_ONE

// Columns of the section that field k belongs to: 0 for a 1-D section, else its component count.
constexpr int grain_section_columns(size_t k) {
  if (kGrainFields[k].comp < 0) return 0;
  int n = 0;
  for (size_t j = 0; j < kGrainFieldCount; ++j) {
    const char *a = kGrainFields[j].section, *b = kGrainFields[k].section;
    while (*a && *a == *b) ++a, ++b;
    n += *a == *b;
  }
  return n;
}

// Calls f(info, column) for every state field of g (GrainArrays, const or not), in table order.
template <class G, class F>
void for_each_grain_field(G& g, F&& f) {
  size_t k = 0;
#define TILLSIM_GRAIN_VISIT(m, ...) f(kGrainFields[k++], g.m);
  TILLSIM_GRAIN_STATE_FIELDS(TILLSIM_GRAIN_VISIT)
#undef TILLSIM_GRAIN_VISIT
}

// Calls f(info, column_a, column_b) for every state field of two GrainArrays, in table order.
template <class G, class F>
void for_each_grain_field_pair(G& a, G& b, F&& f) {
  size_t k = 0;
#define TILLSIM_GRAIN_VISIT(m, ...) f(kGrainFields[k++], a.m, b.m);
  TILLSIM_GRAIN_STATE_FIELDS(TILLSIM_GRAIN_VISIT)
#undef TILLSIM_GRAIN_VISIT
}

}  // namespace tillsim
