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

  // Fill from a state (id order, slot == id; the grain of row i has id first_id + i) and write
  // back into a state in id order.
  void load(const State& s, uint32_t first_id = 0);
  void store(State& s) const;
  // The grains of slots[0..] into s.grains and s.history, row i from slot slots[i] (partners stay
  // global ids): store() is this over every slot in id order.
  void store_rows(const std::vector<uint32_t>& slots, State& s) const;

  // Reorder every per-grain array so that slot s holds what was in slot order[s]. The history
  // stays where it is: its column index h_col moves with the grain.
  void reorder(const std::vector<uint32_t>& order);
  // Move history column h_col[s] to column s for every slot (locality; results do not change).
  void compact_history();

  // A grain as bytes, for moving grains between storages (the decomposed backend's ranks): every
  // field of the table and the grain's history column, record_bytes(max_contacts) of them.
  static size_t record_bytes(int32_t max_contacts);
  void append_record(uint32_t slot, std::vector<unsigned char>& out) const;
  // The x and y coordinates held by a record (m), read without unpacking it.
  static Real record_x(const unsigned char* record);
  static Real record_y(const unsigned char* record);
  // The storage made of `count` records, slot k from record k (its history in column k); the
  // cell bounds are left to the caller's sort.
  void load_records(const unsigned char* records, uint32_t count, int32_t max_contacts);
  // The storage made of the grains of `from` in slots keep[0..] (slot k from keep[k], with its
  // history), then `count` records: what load_records of their records gives, without packing
  // the kept grains.
  void load_kept_and_records(const GrainStorage& from, const std::vector<uint32_t>& keep,
                             const unsigned char* records, uint32_t count);

  std::vector<uint32_t> cell_start, cell_end;

 private:
  // A storage of n grains, slots [first, n) from the records (the others zero, for the caller).
  void load_records_at(const unsigned char* records, uint32_t first, uint32_t n, int32_t max_contacts);

  uint32_t n_ = 0;
  int32_t max_contacts_ = 0;
  // One vector per field of the table (grain_fields.h), named as in GrainView: the SoA layout.
  struct Columns {
#define TILLSIM_GRAIN_COLUMN(m, v, T, ...) std::vector<T> v;
    TILLSIM_GRAIN_FIELDS(TILLSIM_GRAIN_COLUMN)
#undef TILLSIM_GRAIN_COLUMN
  };
  Columns c_;
  std::vector<uint32_t> h_partner_;
  std::vector<Real> h_d_[3];
};

}  // namespace tillsim
