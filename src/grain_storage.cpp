#include "grain_storage.h"

#include <algorithm>
#include <cstddef>
#include <cstring>
#include <string_view>
#include <type_traits>

namespace tillsim {

void GrainStorage::resize(uint32_t n, int32_t max_contacts) {
  n_ = n;
  max_contacts_ = max_contacts;
#define TILLSIM_GRAIN_ZERO(m, v, T, ...) c_.v.assign(n, T(0));
  TILLSIM_GRAIN_FIELDS(TILLSIM_GRAIN_ZERO)
#undef TILLSIM_GRAIN_ZERO
  for (uint32_t s = 0; s < n; ++s) c_.h_col[s] = s;
  const size_t slots = size_t(n) * size_t(max_contacts);
  h_partner_.assign(slots, kNoPartner);
  for (int c = 0; c < 3; ++c) h_d_[c].assign(slots, Real(0));
}

GrainView GrainStorage::view() {
  GrainView v;
  v.n = n_;
#define TILLSIM_GRAIN_POINT(m, vm, ...) v.vm = c_.vm.data();
  TILLSIM_GRAIN_FIELDS(TILLSIM_GRAIN_POINT)
#undef TILLSIM_GRAIN_POINT
  v.h_partner = h_partner_.data();
  v.h_dx = h_d_[0].data(), v.h_dy = h_d_[1].data(), v.h_dz = h_d_[2].data();
  v.cell_start = cell_start.data();
  v.cell_end = cell_end.data();
  return v;
}

void GrainStorage::load(const State& s, uint32_t first_id) {
  const GrainArrays& g = s.grains;
  resize(uint32_t(g.size()), s.params.max_contacts);
#define TILLSIM_GRAIN_LOAD(m, v, ...) c_.v = g.m;
  TILLSIM_GRAIN_STATE_FIELDS(TILLSIM_GRAIN_LOAD)
#undef TILLSIM_GRAIN_LOAD
  for (uint32_t i = 0; i < n_; ++i) c_.id[i] = first_id + i;  // (and h_col[i] = i from resize)
  const ContactHistory& h = s.history;
  for (uint32_t i = 0; i < n_; ++i) {
    const uint64_t b = h.offset[i], e = h.offset[i + 1];
    for (uint64_t k = b; k < e; ++k) {
      const size_t slot = size_t(k - b) * n_ + i;
      h_partner_[slot] = h.partner[k];
      h_d_[0][slot] = h.dx[k];
      h_d_[1][slot] = h.dy[k];
      h_d_[2][slot] = h.dz[k];
    }
  }
}

void GrainStorage::store(State& s) const {
  std::vector<uint32_t> slot_of(n_);
  for (uint32_t sl = 0; sl < n_; ++sl) slot_of[c_.id[sl]] = sl;
  store_rows(slot_of, s);
}

void GrainStorage::store_rows(const std::vector<uint32_t>& slots, State& s) const {
  GrainArrays& g = s.grains;
  const size_t n = slots.size();
  g.resize(n);
  for (size_t i = 0; i < n; ++i) {
    const uint32_t sl = slots[i];
#define TILLSIM_GRAIN_STORE(m, v, ...) g.m[i] = c_.v[sl];
    TILLSIM_GRAIN_STATE_FIELDS(TILLSIM_GRAIN_STORE)
#undef TILLSIM_GRAIN_STORE
  }
  // History in row order, compressed rows.
  ContactHistory& h = s.history;
  h.clear_for(n);
  for (size_t i = 0; i < n; ++i) {
    const uint32_t col = c_.h_col[slots[i]];
    for (int32_t k = 0; k < max_contacts_; ++k) {
      const size_t e = size_t(k) * n_ + col;
      if (h_partner_[e] == kNoPartner) break;
      h.partner.push_back(h_partner_[e]);
      h.dx.push_back(h_d_[0][e]);
      h.dy.push_back(h_d_[1][e]);
      h.dz.push_back(h_d_[2][e]);
    }
    h.offset[i + 1] = h.partner.size();
  }
}

size_t GrainStorage::record_bytes(int32_t max_contacts) {
  size_t b = 0;
#define TILLSIM_GRAIN_BYTES(m, v, T, ...) b += sizeof(T);
  TILLSIM_GRAIN_FIELDS(TILLSIM_GRAIN_BYTES)
#undef TILLSIM_GRAIN_BYTES
  return b + size_t(max_contacts) * (sizeof(uint32_t) + 3 * sizeof(Real));
}

namespace {

// A position field of a record: its fields are in table order, so `name` is after the fields
// before it in the table.
Real record_field(const unsigned char* record, std::string_view name) {
  size_t at = 0;
  bool found = false;
#define TILLSIM_GRAIN_OFFSET(m, v, T, ...)                  \
  if (!found && std::string_view(#v) == name) found = true; \
  if (!found) at += sizeof(T);
  TILLSIM_GRAIN_FIELDS(TILLSIM_GRAIN_OFFSET)
#undef TILLSIM_GRAIN_OFFSET
  Real u;
  std::memcpy(&u, record + at, sizeof u);
  return u;
}

}  // namespace

Real GrainStorage::record_x(const unsigned char* record) { return record_field(record, "x"); }
Real GrainStorage::record_y(const unsigned char* record) { return record_field(record, "y"); }

void GrainStorage::append_record(uint32_t slot, std::vector<unsigned char>& out) const {
  const size_t at = out.size();
  out.resize(at + record_bytes(max_contacts_));
  unsigned char* p = out.data() + at;
  auto put = [&p](const void* v, size_t bytes) {
    std::memcpy(p, v, bytes);
    p += bytes;
  };
#define TILLSIM_GRAIN_PUT(m, v, T, ...) put(&c_.v[slot], sizeof(T));
  TILLSIM_GRAIN_FIELDS(TILLSIM_GRAIN_PUT)
#undef TILLSIM_GRAIN_PUT
  const uint32_t col = c_.h_col[slot];
  for (int32_t k = 0; k < max_contacts_; ++k) {
    const size_t e = size_t(k) * n_ + col;
    put(&h_partner_[e], sizeof(uint32_t));
    for (int c = 0; c < 3; ++c) put(&h_d_[c][e], sizeof(Real));
  }
}

void GrainStorage::load_records(const unsigned char* records, uint32_t count, int32_t max_contacts) {
  load_records_at(records, 0, count, max_contacts);
}

void GrainStorage::load_records_at(const unsigned char* records, uint32_t first, uint32_t n, int32_t max_contacts) {
  resize(n, max_contacts);
  const uint32_t count = n;
  const unsigned char* p = records;
  auto get = [&p](void* v, size_t bytes) {
    std::memcpy(v, p, bytes);
    p += bytes;
  };
  for (uint32_t s = first; s < n; ++s) {
#define TILLSIM_GRAIN_GET(m, v, T, ...) get(&c_.v[s], sizeof(T));
    TILLSIM_GRAIN_FIELDS(TILLSIM_GRAIN_GET)
#undef TILLSIM_GRAIN_GET
    c_.h_col[s] = s;
    for (int32_t k = 0; k < max_contacts; ++k) {
      const size_t e = size_t(k) * count + s;
      get(&h_partner_[e], sizeof(uint32_t));
      for (int c = 0; c < 3; ++c) get(&h_d_[c][e], sizeof(Real));
    }
  }
}

void GrainStorage::load_kept_and_records(const GrainStorage& from, const std::vector<uint32_t>& keep,
                                         const unsigned char* records, uint32_t count) {
  const uint32_t kept = uint32_t(keep.size());
  load_records_at(records, kept, kept + count, from.max_contacts_);
#define TILLSIM_GRAIN_KEEP(m, v, ...) \
  for (uint32_t k = 0; k < kept; ++k) c_.v[k] = from.c_.v[keep[k]];
  TILLSIM_GRAIN_FIELDS(TILLSIM_GRAIN_KEEP)
#undef TILLSIM_GRAIN_KEEP
  for (int32_t r = 0; r < max_contacts_; ++r) {
    const size_t row = size_t(r) * n_, from_row = size_t(r) * from.n_;
    for (uint32_t k = 0; k < kept; ++k) {
      const size_t e = from_row + from.c_.h_col[keep[k]];
      h_partner_[row + k] = from.h_partner_[e];
      for (int c = 0; c < 3; ++c) h_d_[c][row + k] = from.h_d_[c][e];
    }
  }
  for (uint32_t k = 0; k < kept; ++k) c_.h_col[k] = k;
}

void GrainStorage::reorder(const std::vector<uint32_t>& order) {
  // Every field, moved or not (the CUDA backend skips the Stay ones: the contact stage rewrites them).
  auto gather = [&](auto& a) {
    std::remove_reference_t<decltype(a)> tmp(n_);
    for (uint32_t s = 0; s < n_; ++s) tmp[s] = a[order[s]];
    a.swap(tmp);
  };
#define TILLSIM_GRAIN_GATHER(m, v, ...) gather(c_.v);
  TILLSIM_GRAIN_FIELDS(TILLSIM_GRAIN_GATHER)
#undef TILLSIM_GRAIN_GATHER
}

void GrainStorage::compact_history() {
  bool identity = true;  // (nothing to move when no grain changed its slot since the last time)
  for (uint32_t s = 0; s < n_ && identity; ++s) identity = c_.h_col[s] == s;
  if (identity) return;
  std::vector<Real> tmp(n_);
  std::vector<uint32_t> tmpu(n_);
  auto gather_rows = [&](auto& table, auto& scratch) {  // row k: entry s <- entry h_col[s]
    for (int32_t k = 0; k < max_contacts_; ++k) {
      const auto row = table.begin() + std::ptrdiff_t(k) * std::ptrdiff_t(n_);
      for (uint32_t s = 0; s < n_; ++s) scratch[s] = row[c_.h_col[s]];
      std::copy(scratch.begin(), scratch.end(), row);
    }
  };
  gather_rows(h_partner_, tmpu);
  for (auto& d : h_d_) gather_rows(d, tmp);
  for (uint32_t s = 0; s < n_; ++s) c_.h_col[s] = s;
}

}  // namespace tillsim
