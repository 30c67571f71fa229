// The folder a command writes into (--output-dir), made ready before any work: created when
// missing; a name that is a file, or a folder that cannot be created, is an InputError naming
// the option and the path.
#pragma once
#include <string>

namespace tillsim {

// Creates `dir` (and its parents) if needed; throws InputError "OPTION 'DIR': ...; use ...".
void prepare_output_dir(const std::string& dir, const std::string& option);

}  // namespace tillsim
