// Fuzz target: the chain CSV reader and the tree file of a chain trial.
#include "fuzz_common.hpp"
#include "jointkin/io/chain_csv.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace jointkin;
  const std::string& path = fuzz::writeInput(data, size, ".csv");
  TrialReadOptions opt = fuzz::readOptions();
  fuzz::expectOnlyJointkinErrors([&] {
    const ChainTrial t = readChainCsv(path, opt);
    // The same bytes as a tree over the trial's sensors.
    readTreeFile(path, t.names);
  });
  opt.resample = true;
  fuzz::expectOnlyJointkinErrors([&] { readChainCsv(path, opt); });
  fuzz::expectOnlyJointkinErrors([&] {
    readTreeFile(path, {"pelvis", "thigh_l", "shank_l", "foot_l"});
  });
  return 0;
}
