// jointkin: the reference CSV of docs/conventions.md (optional input, for evaluation):
//   t, q1_w, q1_x, q1_y, q1_z, q2_w, q2_x, q2_y, q2_z   = q_BR1, q_BR2
// A row whose quaternion is NaN or missing is an occluded sample: kept as
// invalid, skipped in metrics, never interpolated over.
#pragma once

#include <string>
#include <vector>

#include "jointkin/math/quaternion.hpp"

namespace jointkin {

struct Reference {
  std::string source;
  std::vector<double> t;
  std::vector<Quat> q_BR1, q_BR2;
  std::vector<char> valid;  ///< both quaternions finite and non-zero
  std::size_t size() const { return t.size(); }
};

/// Reads and checks a reference CSV; throws InputError naming file, line, column.
Reference readReferenceCsv(const std::string& path);

/// The reference at the estimate's times: nearest sample within half a
/// reference interval when the rates agree (within 1 %), otherwise slerp
/// between the neighbouring reference samples (both must be valid).
/// Returns q_R1R2 = q_BR1* q_BR2 per time; `valid` marks the usable ones.
std::vector<Quat> referenceRelativeAt(const Reference& ref, const std::vector<double>& t,
                                      std::vector<char>& valid);

}  // namespace jointkin
