// Fuzz target: the JSON reader (reports, simulator metadata); what it
// accepts must survive a dump and a second parse unchanged.
#include <cstdlib>

#include "fuzz_common.hpp"
#include "jointkin/io/json_file.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace jointkin;
  const std::string text(reinterpret_cast<const char*>(data), size);
  fuzz::expectOnlyJointkinErrors([&] {
    const Json v = json::parse(text, "<fuzz>");
    const std::string once = json::dump(v, 1);
    if (json::dump(json::parse(once, "<dump>"), 1) != once) std::abort();
  });
  return 0;
}
