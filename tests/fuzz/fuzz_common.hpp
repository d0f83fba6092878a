// jointkin fuzz targets: the input as a file (the readers take paths), and
// the rule that every failure must be a jointkin::Error -- anything else
// (another exception, a crash, a leak, undefined behaviour) is a finding.
#pragma once

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "jointkin/error.hpp"
#include "jointkin/io/trial_csv.hpp"

namespace jointkin::fuzz {

/// A scratch file per process (in /dev/shm when there is one), rewritten
/// for every input.
inline const std::string& writeInput(const std::uint8_t* data, std::size_t size,
                                     const char* ext) {
  static const std::string path = [&] {
    const char* dir = access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp";
    return std::string(dir) + "/jointkin_fuzz_" + std::to_string(getpid()) + ext;
  }();
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) std::abort();
  if (size && std::fwrite(data, 1, size, f) != size) std::abort();
  std::fclose(f);
  return path;
}

/// Read options that let short inputs through to the row checks.
inline TrialReadOptions readOptions() {
  TrialReadOptions opt;
  opt.min_samples = 2;
  return opt;
}

/// Runs f(); a jointkin::Error is the expected way to refuse bad input.
template <typename F>
void expectOnlyJointkinErrors(F f) {
  try {
    f();
  } catch (const jointkin::Error&) {
  }
}

}  // namespace jointkin::fuzz
