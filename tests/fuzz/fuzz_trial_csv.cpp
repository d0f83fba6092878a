// Fuzz target: the trial CSV reader (file and stream paths).
#include <sstream>

#include "fuzz_common.hpp"
#include "jointkin/io/trial_stream.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace jointkin;
  const std::string& path = fuzz::writeInput(data, size, ".csv");
  TrialReadOptions opt = fuzz::readOptions();
  fuzz::expectOnlyJointkinErrors([&] { readTrialCsv(path, opt); });
  opt.resample = true;
  fuzz::expectOnlyJointkinErrors([&] { readTrialCsv(path, opt); });
  fuzz::expectOnlyJointkinErrors([&] {
    std::istringstream in(std::string(reinterpret_cast<const char*>(data), size));
    TrialStreamReader reader(in, "<fuzz>", opt);
    TrialRow row;
    while (reader.next(row)) {
    }
  });
  return 0;
}
