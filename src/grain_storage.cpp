#include "grain_storage.h"

#include <algorithm>
#include <cstddef>

namespace tillsim {

void GrainStorage::resize(uint32_t n, int32_t max_contacts) {
  n_ = n;
  max_contacts_ = max_contacts;
  for (auto& a : real_) a.assign(n, Real(0));
  flags_.assign(n, 0);
  id_.assign(n, 0);
  n_contacts_.assign(n, 0);
  h_row_.resize(n);
  for (uint32_t s = 0; s < n; ++s) h_row_[s] = s;
  const size_t slots = size_t(n) * size_t(max_contacts);
  h_partner_.assign(slots, kNoPartner);
  for (int c = 0; c < 3; ++c) h_d_[c].assign(slots, Real(0));
}

GrainView GrainStorage::view() {
  GrainView v;
  v.n = n_;
  Real* p[kRealFields];
  for (int f = 0; f < kRealFields; ++f) p[f] = real_[f].data();
  v.x = p[X], v.y = p[Y], v.z = p[Z], v.r = p[R];
  v.vx = p[VX], v.vy = p[VY], v.vz = p[VZ];
  v.wx = p[WX], v.wy = p[WY], v.wz = p[WZ];
  v.ax = p[AX], v.ay = p[AY], v.az = p[AZ];
  v.fx = p[FX], v.fy = p[FY], v.fz = p[FZ];
  v.tx = p[TX], v.ty = p[TY], v.tz = p[TZ];
  v.wall_fz = p[WALLFZ];
  v.flags = flags_.data();
  v.id = id_.data();
  v.n_contacts = n_contacts_.data();
  v.h_row = h_row_.data();
  v.h_partner = h_partner_.data();
  v.h_dx = h_d_[0].data(), v.h_dy = h_d_[1].data(), v.h_dz = h_d_[2].data();
  v.cell_start = cell_start.data();
  v.cell_end = cell_end.data();
  return v;
}

void GrainStorage::load(const State& s) {
  const GrainArrays& g = s.grains;
  resize(uint32_t(g.size()), s.params.max_contacts);
  const std::vector<Real>* src[kRealFields] = {&g.x,  &g.y,  &g.z,  &g.radius, &g.vx, &g.vy, &g.vz,
                                                &g.wx, &g.wy, &g.wz, &g.ax,     &g.ay, &g.az, &g.fx,
                                                &g.fy, &g.fz, &g.tx, &g.ty,     &g.tz, nullptr};
  for (int f = 0; f < kRealFields; ++f)
    if (src[f]) real_[f] = *src[f];
  flags_ = g.flags;
  n_contacts_ = g.n_contacts;
  for (uint32_t i = 0; i < n_; ++i) id_[i] = i;  // (and h_row_[i] = i from resize)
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
  GrainArrays& g = s.grains;
  g.resize(n_);
  std::vector<Real>* dst[kRealFields] = {&g.x,  &g.y,  &g.z,  &g.radius, &g.vx, &g.vy, &g.vz,
                                          &g.wx, &g.wy, &g.wz, &g.ax,     &g.ay, &g.az, &g.fx,
                                          &g.fy, &g.fz, &g.tx, &g.ty,     &g.tz, nullptr};
  for (uint32_t sl = 0; sl < n_; ++sl) {
    const uint32_t i = id_[sl];
    for (int f = 0; f < kRealFields; ++f)
      if (dst[f]) (*dst[f])[i] = real_[f][sl];
    g.flags[i] = flags_[sl];
    g.n_contacts[i] = n_contacts_[sl];
  }
  // History in id order, compressed rows.
  std::vector<uint32_t> slot_of(n_);
  for (uint32_t sl = 0; sl < n_; ++sl) slot_of[id_[sl]] = sl;
  ContactHistory& h = s.history;
  h.clear_for(n_);
  for (uint32_t i = 0; i < n_; ++i) {
    const uint32_t col = h_row_[slot_of[i]];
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

void GrainStorage::reorder(const std::vector<uint32_t>& order) {
  std::vector<Real> tmp(n_);
  for (auto& a : real_) {
    for (uint32_t s = 0; s < n_; ++s) tmp[s] = a[order[s]];
    a.swap(tmp);
  }
  std::vector<uint32_t> tmpu(n_);
  for (auto* a : {&flags_, &id_, &n_contacts_, &h_row_}) {
    for (uint32_t s = 0; s < n_; ++s) tmpu[s] = (*a)[order[s]];
    a->swap(tmpu);
  }
}

void GrainStorage::compact_history() {
  bool identity = true;  // (nothing to move when no grain changed its slot since the last time)
  for (uint32_t s = 0; s < n_ && identity; ++s) identity = h_row_[s] == s;
  if (identity) return;
  std::vector<Real> tmp(n_);
  std::vector<uint32_t> tmpu(n_);
  auto gather_rows = [&](auto& table, auto& scratch) {  // row k: entry s <- entry h_row[s]
    for (int32_t k = 0; k < max_contacts_; ++k) {
      const auto row = table.begin() + std::ptrdiff_t(k) * std::ptrdiff_t(n_);
      for (uint32_t s = 0; s < n_; ++s) scratch[s] = row[h_row_[s]];
      std::copy(scratch.begin(), scratch.end(), row);
    }
  };
  gather_rows(h_partner_, tmpu);
  for (auto& d : h_d_) gather_rows(d, tmp);
  for (uint32_t s = 0; s < n_; ++s) h_row_[s] = s;
}

}  // namespace tillsim
