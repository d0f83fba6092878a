// jointkin: the reference CSVs of docs/conventions.md (optional input, for evaluation):
//   t, q1_w, q1_x, q1_y, q1_z, q2_w, q2_x, q2_y, q2_z   = q_BR1, q_BR2
// and for a chain, one body per sensor:
//   t, NAME_q_w, NAME_q_x, NAME_q_y, NAME_q_z, ...      = q_BR of NAME's body
// A row whose quaternion is NaN or missing is an occluded sample: kept as
// invalid, skipped in metrics, never interpolated over.
#pragma once

#include <optional>
#include <string>
#include <utility>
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

/// A chain's reference: one reference body (marker cluster) per sensor,
/// named as the sensor.
struct ChainReference {
  std::string source;
  std::vector<double> t;
  std::vector<std::string> names;            ///< bodies, in the file's order
  std::vector<std::vector<Quat>> q_BR;       ///< per body, per sample
  std::vector<std::vector<char>> valid;      ///< per body: finite and non-zero
  std::size_t size() const { return t.size(); }
  /// The body named `name`, or names.size() when there is none.
  std::size_t find(const std::string& name) const;
  /// The bodies of joint "PARENT-CHILD" (parent's index first), when both are bodies.
  std::optional<std::pair<std::size_t, std::size_t>> findJoint(const std::string& joint) const;
  /// Bodies a and b as a two-body reference (q_BR1 = a, q_BR2 = b; a sample
  /// is valid where both are).
  Reference pair(std::size_t a, std::size_t b) const;
};

/// Reads and checks a chain reference CSV (every `NAME_q_w` column with its
/// `NAME_q_x`, `_q_y`, `_q_z` is a body; other columns are ignored); throws
/// InputError naming file, line, column.
ChainReference readChainReferenceCsv(const std::string& path);

/// The reference at the estimate's times: nearest sample within half a
/// reference interval when the rates agree (within 1 %), otherwise slerp
/// between the neighbouring reference samples (both must be valid).
/// Returns q_R1R2 = q_BR1* q_BR2 per time; `valid` marks the usable ones.
std::vector<Quat> referenceRelativeAt(const Reference& ref, const std::vector<double>& t,
                                      std::vector<char>& valid);

}  // namespace jointkin
