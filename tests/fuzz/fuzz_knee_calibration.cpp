// Fuzz target: a knee calibration read from JSON (smooth --knee-calibration,
// Python knee_calibration=): what it accepts has unit quaternions and a side,
// and survives being written as the report's `anatomical` object and read
// back unchanged.
#include <cmath>
#include <cstdlib>

#include "fuzz_common.hpp"
#include "jointkin/anatomy/knee.hpp"
#include "jointkin/io/json_file.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace jointkin;
  const std::string text(reinterpret_cast<const char*>(data), size);
  fuzz::expectOnlyJointkinErrors([&] {
    const KneeCalibration c = kneeCalibrationFromJson(json::parse(text, "<fuzz>"), "<fuzz>");
    for (const Quat* q : {&c.q_S1F, &c.q_S2T}) {
      if (!q->coeffs().allFinite() || std::abs(q->norm() - 1.0) > 1e-12) std::abort();
    }
    const KneeCalibration d = kneeCalibrationFromJson(kneeCalibrationJson(c), "<again>");
    if (d.side != c.side) std::abort();
    // Written with w >= 0: the same rotation, q or -q.
    for (const auto& [a, b] : {std::pair{&c.q_S1F, &d.q_S1F}, std::pair{&c.q_S2T, &d.q_S2T}}) {
      if (std::abs(std::abs(a->dot(*b)) - 1.0) > 1e-12) std::abort();
    }
  });
  return 0;
}
