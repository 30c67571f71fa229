// The list of inputs of an ensemble (`tillsim run --inputs LIST`): a text file with one input
// path per line; blank lines and lines starting with '#' (after spaces) are skipped, spaces
// around a path are dropped, and a relative path is relative to the list file's folder.
#pragma once
#include <string>
#include <vector>

namespace tillsim {

// The paths of list file `path`; throws InputError naming it when it cannot be read or names no
// input.
std::vector<std::string> read_input_list(const std::string& path);

}  // namespace tillsim
