#include "tillsim/run/input_list.h"

#include <filesystem>
#include <fstream>

#include "tillsim/error.h"

namespace tillsim {

namespace fs = std::filesystem;

std::vector<std::string> read_input_list(const std::string& path) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec))
    throw InputError(path + ": --inputs: no such file (a text file with one input path per line)");
  std::ifstream in(path);
  if (!in) throw InputError(path + ": --inputs: cannot be read");
  const fs::path folder = fs::path(path).parent_path();
  std::vector<std::string> out;
  for (std::string line; std::getline(in, line);) {
    const size_t a = line.find_first_not_of(" \t\r");
    if (a == std::string::npos || line[a] == '#') continue;  // blank or a comment
    const size_t b = line.find_last_not_of(" \t\r");
    const fs::path p = line.substr(a, b - a + 1);
    out.push_back(p.is_absolute() ? p.string() : (folder / p).string());
  }
  if (in.bad()) throw InputError(path + ": --inputs: cannot be read");
  if (out.empty()) throw InputError(path + ": --inputs: names no input (one path per line; '#' starts a comment)");
  return out;
}

}  // namespace tillsim
