// What this build stores, as JSON (tillsim schema --json): the grain-field table (grain_fields.h),
// the grain sections it defines and every section write_state writes, in file order. Other
// languages check their copy of the layout against it (python/tests/test_schema.py).
#pragma once
#include <ostream>

namespace tillsim {

void print_schema_json(std::ostream& out);

}  // namespace tillsim
