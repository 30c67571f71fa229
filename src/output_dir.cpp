#include "tillsim/output_dir.h"

#include <filesystem>
#include <system_error>

#include "tillsim/error.h"

namespace tillsim {

void prepare_output_dir(const std::string& dir, const std::string& option) {
  namespace fs = std::filesystem;
  const std::string what = option + " '" + dir + "': ";
  std::error_code ec;
  const fs::file_status st = fs::status(dir, ec);
  if (fs::exists(st) && !fs::is_directory(st))
    throw InputError(what + "not a directory (a file of that name exists): use another " + option);
  if (fs::is_directory(st)) return;
  fs::create_directories(dir, ec);
  if (ec) throw InputError(what + "cannot create the directory (" + ec.message() + "): use another " + option);
}

}  // namespace tillsim
