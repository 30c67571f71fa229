// The contact history of one grain: up to max_contacts rows (partner, tangential displacement)
// in the grain's column of the history table, and the rules for reading and rewriting them each
// step. The rows may live in the table (TableColumnRows) or in a packed copy of the column
// (PackedColumnRows: the lane gather's shared memory); BasicHistoryColumn holds the rules over
// either, so the serial gather and the lane gather apply the same ones.
#pragma once
#include "tillsim/physics/grain_view.h"

namespace tillsim {

// Column h of the table: entry k at k * n + h of the h_* arrays (GrainView::h_col gives h).
struct TableColumnRows {
  uint32_t* partner;
  Real *dx, *dy, *dz;
  uint32_t n;  // stride between entries: the grain count
  uint32_t h;  // the column

  TILLSIM_HD TableColumnRows(const GrainView& g, uint32_t column)
      : partner(g.h_partner), dx(g.h_dx), dy(g.h_dy), dz(g.h_dz), n(g.n), h(column) {}
  TILLSIM_HD uint64_t e(uint32_t k) const { return uint64_t(k) * n + h; }
  TILLSIM_HD uint32_t partner_at(uint32_t k) const { return partner[e(k)]; }
  TILLSIM_HD Vec3 d_at(uint32_t k) const { return {dx[e(k)], dy[e(k)], dz[e(k)]}; }
  TILLSIM_HD void set(uint32_t k, uint32_t p, Vec3 d) const {
    partner[e(k)] = p;
    dx[e(k)] = d.x;
    dy[e(k)] = d.y;
    dz[e(k)] = d.z;
  }
  TILLSIM_HD void set_partner(uint32_t k, uint32_t p) const { partner[e(k)] = p; }
  TILLSIM_HD void move(uint32_t from, uint32_t to) const {
    partner[e(to)] = partner[e(from)];
    dx[e(to)] = dx[e(from)];
    dy[e(to)] = dy[e(from)];
    dz[e(to)] = dz[e(from)];
  }
};

// A packed copy of a column: the partners in a row, the displacements as (x, y, z) triples.
struct PackedColumnRows {
  uint32_t* partner;  // max_contacts entries
  Real* d;            // 3 max_contacts entries

  TILLSIM_HD uint32_t partner_at(uint32_t k) const { return partner[k]; }
  TILLSIM_HD Vec3 d_at(uint32_t k) const { return {d[3 * k], d[3 * k + 1], d[3 * k + 2]}; }
  // Entry k of the table's column t into entry k of the copy (the displacement of a row only).
  TILLSIM_HD void copy_from(const TableColumnRows& t, uint32_t k) const {
    const uint32_t q = t.partner_at(k);
    partner[k] = q;
    if (q != kNoPartner) d[3 * k] = t.dx[t.e(k)], d[3 * k + 1] = t.dy[t.e(k)], d[3 * k + 2] = t.dz[t.e(k)];
  }
};

// The history of one grain during its gather. On entry the column holds the step before's rows
// up to the first kNoPartner (n_old of them); on exit this step's rows in gather order (the
// order the sums use).
// In place (take / put / close, the serial gather): the result is the same as reading an old
// table and writing a new one, with one table instead of two. While the gather runs, entries
// [written, old_end) hold the old rows not matched yet: take() finds a partner's row there and
// moves the row at `written` into its place, which frees entry `written` for put(). Every entry
// is read and written by this one grain only, so the gathers of all grains may run at once.
// From a copy (lookup, the lane gather): the old rows stay where they are, and this step's rows
// go to the table at their rank (store_rank), where fits(rank).
// Capacity: the old rows and the new contacts must fit max_contacts together, i.e. needed() =
// (old rows) + (contacts with no old row) <= max_contacts; else the run stops with the contact
// overflow error. When the column is full a new contact is not stored (no old row is dropped),
// so needed() is exact in that step too, and the same in both ways of use.
template <class Rows>
struct BasicHistoryColumn {
  Rows rows;
  uint32_t maxc;          // max_contacts
  uint32_t contacts = 0;  // this step's contacts so far (may exceed maxc)
  uint32_t written = 0;   // of those, stored in entries [0, written)
  uint32_t old_end = 0;
  uint32_t n_old = 0, n_unmatched = 0;
  bool store_next = true;  // whether put() stores (false when take() found the column full)

  TILLSIM_HD BasicHistoryColumn(const Rows& r, int32_t max_contacts) : rows(r), maxc(uint32_t(max_contacts)) {
    count_old_rows();
  }
  TILLSIM_HD BasicHistoryColumn(const GrainView& g, uint32_t h, int32_t max_contacts)
      : rows(g, h), maxc(uint32_t(max_contacts)) {
    count_old_rows();
  }
  // The step before's rows: up to the first kNoPartner.
  TILLSIM_HD void count_old_rows() {
    while (fits(old_end) && rows.partner_at(old_end) != kNoPartner) ++old_end;
    n_old = old_end;
  }

  // Whether the column has an entry k (k < max_contacts).
  TILLSIM_HD bool fits(uint32_t k) const { return k < maxc; }

  // The step before's tangential displacement for `p` (zero for a new contact), from the old
  // rows not matched yet; entry `written` is free afterwards, unless the column is full (an
  // overflow step: put() then stores nothing).
  TILLSIM_HD Vec3 take(uint32_t p) {
    store_next = true;
    for (uint32_t m = written; m < old_end; ++m) {
      if (rows.partner_at(m) != p) continue;
      const Vec3 d = rows.d_at(m);
      if (m != written) rows.move(written, m);
      return d;
    }
    ++n_unmatched;
    if (written < old_end) {  // entry `written` holds an unmatched old row: keep it at the end
      if (fits(old_end))
        rows.move(written, old_end++);
      else
        store_next = false;
    } else if (fits(written)) {
      old_end = written + 1;
    } else {
      store_next = false;
    }
    return {0, 0, 0};
  }
  // This step's next contact, stored at entry `written` when take() left it free.
  TILLSIM_HD void put(uint32_t p, Vec3 d) {
    ++contacts;
    if (!store_next) return;
    rows.set(written, p, d);
    ++written;
  }
  TILLSIM_HD void close() { end_rows(rows, written); }

  // The old row of `p` without moving anything (*found false and zero for a new contact; the
  // caller counts those in n_unmatched).
  TILLSIM_HD Vec3 lookup(uint32_t p, bool* found) const {
    for (uint32_t m = 0; m < old_end; ++m)
      if (rows.partner_at(m) == p) {
        *found = true;
        return rows.d_at(m);
      }
    *found = false;
    return {0, 0, 0};
  }
  // This step's contact number `rank` (from 0) into the table column t (nothing past max_contacts).
  TILLSIM_HD void store_rank(const TableColumnRows& t, uint32_t rank, uint32_t p, Vec3 d) const {
    if (fits(rank)) t.set(rank, p, d);
  }
  // The end of the rows of column r after entry k - 1 (none when every entry is a row).
  template <class R>
  TILLSIM_HD void end_rows(const R& r, uint32_t k) const {
    if (fits(k)) r.set_partner(k, kNoPartner);
  }

  TILLSIM_HD uint32_t needed() const { return n_old + n_unmatched; }
};

// The in-place column of the serial gather.
using HistoryColumn = BasicHistoryColumn<TableColumnRows>;

// What the gather stores as the grain's contact count: the contacts, or the history entries
// needed when those exceed max_contacts (the overflow check compares it with max_contacts).
TILLSIM_HD inline uint32_t contact_count_or_overflow(uint32_t contacts, uint32_t needed, int32_t max_contacts) {
  return needed > uint32_t(max_contacts) ? (needed > contacts ? needed : contacts) : contacts;
}

}  // namespace tillsim
