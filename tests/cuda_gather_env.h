// Selects the CUDA backend's contact gather for the CUDA backends made while it lives, through
// TILLSIM_CUDA_GATHER (read when a backend is made); restores the previous value at the end.
// Backend names in the parameterized suites: "cuda" (auto choice) or "cuda:GATHER".
#pragma once
#include <cstdlib>
#include <string>

namespace tillsim::test {

// The gathers every CUDA suite runs: one thread per grain, and the multi-lane gather at 8 lanes
// (the auto choice for small systems) and at 32 lanes (a whole warp per grain).
inline const std::string kCudaGathers[] = {"thread", "lanes8", "warp"};

class ScopedCudaGather {
 public:
  explicit ScopedCudaGather(const std::string& gather) {
    const char* old = std::getenv(kVar);
    had_ = old != nullptr;
    if (had_) old_ = old;
    if (gather.empty())
      unsetenv(kVar);
    else
      setenv(kVar, gather.c_str(), 1);
  }
  ~ScopedCudaGather() {
    if (had_)
      setenv(kVar, old_.c_str(), 1);
    else
      unsetenv(kVar);
  }
  ScopedCudaGather(const ScopedCudaGather&) = delete;
  ScopedCudaGather& operator=(const ScopedCudaGather&) = delete;

 private:
  static constexpr const char* kVar = "TILLSIM_CUDA_GATHER";
  bool had_ = false;
  std::string old_;
};

// "cuda:lanes8" -> backend "cuda", gather "lanes8"; "cpu" -> "cpu", "".
inline std::string backend_of(const std::string& param) { return param.substr(0, param.find(':')); }
inline std::string gather_of(const std::string& param) {
  const size_t c = param.find(':');
  return c == std::string::npos ? std::string() : param.substr(c + 1);
}

}  // namespace tillsim::test
