// Host-side grain arrays in slot (cell-sorted) order, with the buffers a re-sort needs.
#pragma once
#include <vector>

#include "tillsim/physics/grain_view.h"
#include "tillsim/state.h"

namespace tillsim {

class GrainStorage {
 public:
  void resize(uint32_t n, int32_t max_contacts);
  uint32_t size() const { return n_; }
  int32_t max_contacts() const { return max_contacts_; }

  GrainView view();
  HistoryView previous_history() const;

  // Fill from a state (id order, slot == id) and write back into a state in id order.
  void load(const State& s);
  void store(State& s) const;

  // Reorder every per-grain array and the history so that slot s holds what was in slot
  // order[s]. The history moves into the "previous" buffer, ready for the contact stage.
  void reorder(const std::vector<uint32_t>& order);
  // Make the current history the previous one without moving grains.
  void keep_order();

  std::vector<uint32_t> cell_start, cell_end;

 private:
  uint32_t n_ = 0;
  int32_t max_contacts_ = 0;
  // Index of each per-grain Real array; one vector per field keeps the SoA layout.
  enum { X, Y, Z, R, VX, VY, VZ, WX, WY, WZ, AX, AY, AZ, FX, FY, FZ, TX, TY, TZ, WALLFZ, kRealFields };
  std::vector<Real> real_[kRealFields];
  std::vector<uint32_t> flags_, id_, n_contacts_;
  std::vector<uint32_t> h_partner_, prev_partner_;
  std::vector<Real> h_d_[3], prev_d_[3];
};

}  // namespace tillsim
