// Environment switches of the CUDA backend for a scope: ScopedEnv, and ScopedCudaGather for
// TILLSIM_CUDA_GATHER (read when a backend is made); each restores the previous value at the end.
// Backend names in the parameterized suites: "cuda" (auto choice) or "cuda:GATHER".
#pragma once
#include <cstdlib>
#include <string>
#include <utility>

namespace tillsim::test {

// The gathers every CUDA suite runs: one thread per grain, and the multi-lane gather at 8 lanes
// (the auto choice for small systems) and at 32 lanes (a whole warp per grain).
inline const std::string kCudaGathers[] = {"thread", "lanes8", "warp"};

// Sets (value non-empty) or unsets (empty) an environment variable while it lives and restores
// the previous value at the end. The CUDA backend reads its TILLSIM_CUDA_* switches when made.
class ScopedEnv {
 public:
  ScopedEnv(std::string name, const std::string& value) : name_(std::move(name)) {
    const char* old = std::getenv(name_.c_str());
    had_ = old != nullptr;
    if (had_) old_ = old;
    if (value.empty())
      unsetenv(name_.c_str());
    else
      setenv(name_.c_str(), value.c_str(), 1);
  }
  ~ScopedEnv() {
    if (had_)
      setenv(name_.c_str(), old_.c_str(), 1);
    else
      unsetenv(name_.c_str());
  }
  ScopedEnv(const ScopedEnv&) = delete;
  ScopedEnv& operator=(const ScopedEnv&) = delete;

 private:
  std::string name_;
  bool had_ = false;
  std::string old_;
};

// The contact gather of the CUDA backends made while it lives ("" = the auto choice).
class ScopedCudaGather : public ScopedEnv {
 public:
  explicit ScopedCudaGather(const std::string& gather) : ScopedEnv("TILLSIM_CUDA_GATHER", gather) {}
};

// "cuda:lanes8" -> backend "cuda", gather "lanes8"; "cpu" -> "cpu", "".
inline std::string backend_of(const std::string& param) { return param.substr(0, param.find(':')); }
inline std::string gather_of(const std::string& param) {
  const size_t c = param.find(':');
  return c == std::string::npos ? std::string() : param.substr(c + 1);
}

}  // namespace tillsim::test
