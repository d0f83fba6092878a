// jointkin: the angles CSV of docs/conventions.md (output of smooth and filter).
//
//   t, q_w, q_x, q_y, q_z, angle_x_deg, angle_y_deg, angle_z_deg [, sigma_*_deg]
//   [, flexion_deg, adduction_deg, rotation_deg [, sigma_flexion_deg, ...]]
//
// q is q_S1S2 written with w >= 0; the angles are the intrinsic Euler angles
// of R_S1S2 in the chosen sequence (default x-y'-z''), in degrees. With another
// sequence the angle columns follow the sequence order (e.g. angle_z_deg first).
#pragma once

#include <string>
#include <vector>

#include "jointkin/math/euler.hpp"
#include "jointkin/math/quaternion.hpp"

namespace jointkin {

/// The anatomical angles' names in their order; the columns are NAME_deg.
inline constexpr const char* kAnatomicalAxes[3] = {"flexion", "adduction", "rotation"};

struct AnglesTable {
  std::vector<double> t;        ///< time [s]
  std::vector<Quat> q_S1S2;     ///< relative orientation per sample
  std::vector<Vec3> sigma_rad;  ///< optional per-axis 1-sigma [rad]; empty = none
  /// Optional anatomical knee angles (flexion, adduction, rotation) [deg] and
  /// their 1-sigma [deg] (anatomy/knee.hpp); empty = none.
  std::vector<Vec3> anatomical_deg, anatomical_sigma_deg;
  EulerSequence euler;          ///< sequence of the angle columns
};

/// Why q cannot be an orientation ("" when it can): not finite, or a norm
/// off 1 by more than 0.1 (all zeros scored as 180 deg before).
std::string quaternionProblem(const Quat& q);

/// The header line (with '\n'); `sigma` adds the sigma_*_deg columns,
/// `anatomical` the flexion/adduction/rotation columns, `anatomical_sigma`
/// their sigma_*_deg.
std::string anglesCsvHeader(const EulerSequence& euler, bool sigma, bool anatomical = false,
                            bool anatomical_sigma = false);
/// Appends one row (with '\n'); the pointers may be null (no such columns).
void appendAnglesCsvRow(std::string& out, double t, const Quat& q_S1S2, const EulerSequence& euler,
                        const Vec3* sigma_rad, const Vec3* anatomical_deg = nullptr,
                        const Vec3* anatomical_sigma_deg = nullptr);

/// Formats the table as CSV text.
std::string formatAnglesCsv(const AnglesTable& table);

/// Writes atomically ("-" = stdout); throws InputError when it cannot.
void writeAnglesCsv(const std::string& path, const AnglesTable& table);

/// Reads an angles CSV (columns by name; the quaternion columns are used,
/// and the anatomical ones when all three are there).
AnglesTable readAnglesCsv(const std::string& path);

}  // namespace jointkin
