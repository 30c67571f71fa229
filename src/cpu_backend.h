// The CPU backend: the reference implementation, OpenMP over grains, same physics functions as CUDA.
#pragma once
#include "grain_storage.h"
#include "tillsim/backend.h"

namespace tillsim {

class CpuBackend final : public Backend {
 public:
  std::string name() const override { return "cpu"; }
  std::string description() const override;
  void upload(const State& s) override;
  void download(State& s) override;
  void advance(int64_t steps) override;
  BackendStatus status() override;
  void set_params(const SimParams& p) override;

  // Stages of one step, public for tests.
  void integrate_first_half();
  void sort_and_bin();
  void compute_contacts(Real dt);
  void integrate_second_half();

 private:
  SimParams params_{};
  CellGrid grid_{};
  GrainStorage g_;
  Real t_ = 0;
  int64_t step_ = 0;
  uint32_t max_seen_ = 0;
  std::vector<uint32_t> cell_of_, order_, cursor_;
};

}  // namespace tillsim
