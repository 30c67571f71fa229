// Errors reported to the user as one line. InputError: a bad file or setting (exit code 2).
// RuntimeError: the run cannot go on (exit code 3).
#pragma once
#include <stdexcept>
#include <string>

namespace tillsim {

struct InputError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct RunError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

}  // namespace tillsim
