// Fuzz target: the per-sensor readers (generic CSV, Xsens MT Manager, DOT),
// chosen by the content as `--imu1` does.
#include "fuzz_common.hpp"
#include "jointkin/io/imu_csv.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace jointkin;
  const std::string& path = fuzz::writeInput(data, size, ".txt");
  fuzz::expectOnlyJointkinErrors([&] { readImuFile(path, fuzz::readOptions()); });
  return 0;
}
