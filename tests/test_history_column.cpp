// HistoryColumn (physics/history_column.h): the in-place update of one grain's history column
// gives exactly what reading an old table and writing a new one gives, and needed() counts the
// union of old rows and new contacts. Random old rows and contact sequences against a reference.
#include <gtest/gtest.h>

#include <algorithm>
#include <random>
#include <vector>

#include "tillsim/physics/contact_gather.h"

namespace tillsim {
namespace {

struct Row {
  uint32_t partner;
  Vec3 d;
};

// A column of `maxc` entries (stride n, at column h) inside a table of n columns.
struct Table {
  uint32_t n, maxc;
  std::vector<uint32_t> partner;
  std::vector<Real> dx, dy, dz;
  Table(uint32_t n_, uint32_t maxc_)
      : n(n_),
        maxc(maxc_),
        partner(size_t(n_) * maxc_, 0xABCDu),
        dx(partner.size(), -7),
        dy(partner.size(), -7),
        dz(partner.size(), -7) {}
  GrainView view() {
    GrainView g{};
    g.n = n;
    g.h_partner = partner.data();
    g.h_dx = dx.data(), g.h_dy = dy.data(), g.h_dz = dz.data();
    return g;
  }
  void set(uint32_t h, const std::vector<Row>& rows) {
    for (size_t k = 0; k < rows.size(); ++k) {
      const size_t e = k * n + h;
      partner[e] = rows[k].partner;
      dx[e] = rows[k].d.x, dy[e] = rows[k].d.y, dz[e] = rows[k].d.z;
    }
    if (rows.size() < maxc) partner[rows.size() * n + h] = kNoPartner;  // garbage after the marker stays
  }
  std::vector<Row> rows(uint32_t h) const {
    std::vector<Row> out;
    for (uint32_t k = 0; k < maxc; ++k) {
      const size_t e = size_t(k) * n + h;
      if (partner[e] == kNoPartner) break;
      out.push_back({partner[e], {dx[e], dy[e], dz[e]}});
    }
    return out;
  }
};

Vec3 new_displacement(uint32_t p, Vec3 old) { return {old.x + Real(p), old.y - Real(1), old.z * Real(2) + Real(0.5)}; }

TEST(HistoryColumn, InPlaceUpdateEqualsTwoTables) {
  std::mt19937 rng(12345);
  int cases = 0, with_old_and_new = 0, overflows = 0;
  for (int trial = 0; trial < 4000; ++trial) {
    const uint32_t maxc = 1 + rng() % 8, n = 5, h = rng() % n;
    // Old rows: distinct partners from a small pool (grain ids and wall codes).
    std::vector<uint32_t> pool;
    for (uint32_t p = 0; p < 12; ++p) pool.push_back(p * 3 + 1);
    pool.push_back(kWallPartnerBase + 1);
    std::shuffle(pool.begin(), pool.end(), rng);
    const uint32_t n_old = rng() % (maxc + 1);
    std::vector<Row> old;
    for (uint32_t k = 0; k < n_old; ++k)
      old.push_back({pool[k], {Real(rng() % 100) / 7, Real(rng() % 100) / 9, Real(rng() % 100) / 11}});
    // This step's contacts: some old partners (any order), some new ones.
    std::vector<uint32_t> now;
    for (uint32_t k = 0; k < pool.size(); ++k)
      if (rng() % 2) now.push_back(pool[k]);
    std::shuffle(now.begin(), now.end(), rng);
    now.resize(std::min<size_t>(now.size(), rng() % (maxc + 2)));

    // Reference: read the old table, write a new one.
    std::vector<Row> expect;
    uint32_t unmatched = 0;
    for (uint32_t p : now) {
      Vec3 d0{0, 0, 0};
      bool found = false;
      for (const Row& r : old)
        if (r.partner == p) d0 = r.d, found = true;
      unmatched += found ? 0 : 1;
      if (expect.size() < maxc) expect.push_back({p, new_displacement(p, d0)});
    }
    const uint32_t needed = n_old + unmatched;

    Table t(n, maxc);
    t.set(h, old);
    const GrainView g = t.view();
    HistoryColumn c(g, h, int32_t(maxc));
    EXPECT_EQ(c.n_old, n_old);
    for (uint32_t p : now) {
      const Vec3 d0 = c.take(p);
      c.put(p, new_displacement(p, d0));
    }
    c.close();
    EXPECT_EQ(c.contacts, now.size());
    EXPECT_EQ(c.needed(), needed) << "trial " << trial << ": exact in overflow steps too (as the lane gather)";
    if (needed > maxc) {  // an overflow: the run stops, the column is not used again
      ++overflows;
      continue;
    }
    ++cases;
    if (n_old > 0 && unmatched > 0) ++with_old_and_new;
    const std::vector<Row> got = t.rows(h);
    ASSERT_EQ(got.size(), expect.size()) << "trial " << trial;
    for (size_t k = 0; k < got.size(); ++k) {
      EXPECT_EQ(got[k].partner, expect[k].partner) << "trial " << trial << " entry " << k;
      EXPECT_EQ(got[k].d.x, expect[k].d.x);
      EXPECT_EQ(got[k].d.y, expect[k].d.y);
      EXPECT_EQ(got[k].d.z, expect[k].d.z);
    }
    // The other columns are untouched.
    for (uint32_t o = 0; o < n; ++o) {
      if (o == h) continue;
      for (uint32_t k = 0; k < maxc; ++k) EXPECT_EQ(t.partner[size_t(k) * n + o], 0xABCDu);
    }
  }
  EXPECT_GT(cases, 1000);
  EXPECT_GT(overflows, 300);
  EXPECT_GT(with_old_and_new, 300);
}

TEST(HistoryColumn, FullColumnKeepsItsOldRows) {
  // The review's case: old row [7], contacts 5 then 7, max_contacts 1. The new contact 5 finds
  // the column full and is not stored; 7 is still matched: needed = 1 + 1 = 2 (the union).
  Table t(1, 1);
  t.set(0, {{7, {1, 2, 3}}});
  const GrainView g = t.view();
  HistoryColumn c(g, 0, 1);
  const Vec3 d5 = c.take(5);
  c.put(5, d5);
  const Vec3 d7 = c.take(7);
  c.put(7, d7);
  c.close();
  EXPECT_EQ(d5.x, 0);
  EXPECT_EQ(d7.x, 1);
  EXPECT_EQ(d7.z, 3);
  EXPECT_EQ(c.contacts, 2u);
  EXPECT_EQ(c.needed(), 2u);
}

TEST(HistoryColumn, OverflowCountsOldAndNewTogether) {
  // Two old rows, three contacts now of which one is old: 2 + 2 = 4 entries needed, 3 available.
  Table t(1, 3);
  t.set(0, {{10, {1, 2, 3}}, {11, {4, 5, 6}}});
  const GrainView g = t.view();
  HistoryColumn c(g, 0, 3);
  for (uint32_t p : {20u, 11u, 21u}) c.put(p, c.take(p));
  c.close();
  EXPECT_EQ(c.needed(), 4u);
  EXPECT_EQ(contact_count_or_overflow(c.contacts, c.needed(), 3), 4u);
  EXPECT_EQ(contact_count_or_overflow(3, 3, 3), 3u);
  EXPECT_EQ(contact_count_or_overflow(2, 3, 3), 2u) << "within capacity the contact count is stored";
}

}  // namespace
}  // namespace tillsim
