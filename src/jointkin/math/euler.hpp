// jointkin: Euler (Tait-Bryan) angles.
//
// Intrinsic sequence i-j'-k'' with R = R_i(a) * R_j(b) * R_k(c); the default
// "xyz" is the Cardan X-Y'-Z'' of docs/conventions.md. Angles in radians here;
// degrees only in files (columns ending _deg).
#pragma once

#include <array>
#include <string>

#include "jointkin/math/quaternion.hpp"

namespace jointkin {

/// A Tait-Bryan sequence: three distinct axes (0 = x, 1 = y, 2 = z).
struct EulerSequence {
  std::array<int, 3> axes{0, 1, 2};

  /// Parses "xyz", "zxy", ... (case-insensitive); throws InputError otherwise.
  static EulerSequence parse(const std::string& name);
  /// Lower-case name, e.g. "xyz".
  std::string name() const;
};

/// Angles (a, b, c) [rad] of R = R_i(a) R_j(b) R_k(c); b in [-pi/2, pi/2].
Vec3 eulerFromRotation(const Mat3& R, const EulerSequence& seq = {});

/// The angles of a unit quaternion's rotation, in degrees.
inline Vec3 eulerDegrees(const Quat& q, const EulerSequence& seq = {}) {
  return eulerFromRotation(q.toRotationMatrix(), seq) * kDegPerRad;
}

/// The rotation R_i(a) R_j(b) R_k(c) for angles [rad].
Mat3 rotationFromEuler(const Vec3& angles, const EulerSequence& seq = {});

}  // namespace jointkin
