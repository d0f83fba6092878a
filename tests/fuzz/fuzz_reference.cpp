// Fuzz target: the reference CSV (two bodies and a chain's) and the angles CSV readers.
#include "fuzz_common.hpp"
#include "jointkin/io/angles_csv.hpp"
#include "jointkin/io/reference_csv.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace jointkin;
  const std::string& path = fuzz::writeInput(data, size, ".csv");
  fuzz::expectOnlyJointkinErrors([&] { readReferenceCsv(path); });
  fuzz::expectOnlyJointkinErrors([&] { readChainReferenceCsv(path); });
  fuzz::expectOnlyJointkinErrors([&] { readAnglesCsv(path); });
  return 0;
}
