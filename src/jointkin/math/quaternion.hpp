// jointkin: quaternion and SO(3) helpers.
//
// QUATERNION ORDER: everywhere in files, docs and Ceres parameter blocks jointkin
// stores quaternions SCALAR FIRST, [w, x, y, z] (Hamilton). Eigen::Quaterniond
// stores x, y, z, w in memory: convert only with the helpers in this header.
//
// q_AB maps coordinates in B to coordinates in A: v_A = q_AB (x) v_B (x) q_AB*.
// Rotation vectors: exp(v) is the rotation by |v| rad about v/|v|.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cmath>

namespace jointkin {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using Quat = Eigen::Quaterniond;

/// Skew-symmetric cross-product matrix: skew(a) * b = a x b.
inline Mat3 skew(const Vec3& a) {
  Mat3 m;
  m << 0.0, -a.z(), a.y(), a.z(), 0.0, -a.x(), -a.y(), a.x(), 0.0;
  return m;
}

/// Quaternion from w-first storage q[0..3] = [w, x, y, z].
inline Quat quatFromWxyz(const double* q) { return Quat(q[0], q[1], q[2], q[3]); }

/// w-first storage [w, x, y, z] of q.
inline std::array<double, 4> quatToWxyz(const Quat& q) { return {q.w(), q.x(), q.y(), q.z()}; }

/// Writes q as [w, x, y, z] into out[0..3].
inline void quatToWxyz(const Quat& q, double* out) {
  out[0] = q.w();
  out[1] = q.x();
  out[2] = q.y();
  out[3] = q.z();
}

/// exp map: rotation vector v [rad] -> unit quaternion. Below 0.2 rad the
/// Taylor series in th^2 to its fifth term,
///   cos(th/2)    = sum_n (-1)^n th^2n / (4^n (2n)!)    = 1 - th^2/8 + th^4/384 - ...
///   sin(th/2)/th = sum_n (-1)^n th^2n / (2 4^n (2n+1)!) = 1/2 - th^2/48 + th^4/3840 - ...
/// is exact to double precision (the first term left out is below 3e-17)
/// and a third of the time of sin and cos: one gyro step or filter
/// correction is well below 0.2 rad.
inline Quat quatExp(const Vec3& v) {
  const double t2 = v.squaredNorm();
  if (t2 < 0.04) {
    const double c =
        1.0 + t2 * (-1.0 / 8.0 + t2 * (1.0 / 384.0 + t2 * (-1.0 / 46080.0 + t2 / 10321920.0)));
    const double k =
        0.5 + t2 * (-1.0 / 48.0 + t2 * (1.0 / 3840.0 + t2 * (-1.0 / 645120.0 + t2 / 185794560.0)));
    return Quat(c, k * v.x(), k * v.y(), k * v.z());
  }
  const double theta = std::sqrt(t2);
  const double half = 0.5 * theta;
  const double k = std::sin(half) / theta;
  return Quat(std::cos(half), k * v.x(), k * v.y(), k * v.z());
}

/// log map: unit quaternion -> rotation vector [rad], angle in [0, pi].
inline Vec3 quatLog(const Quat& q_in) {
  Quat q = q_in;
  if (q.w() < 0.0) q.coeffs() = -q.coeffs();  // same rotation, shorter way
  const Vec3 u = q.vec();
  const double s = u.norm();
  if (s < 1e-12) return 2.0 * u / std::max(q.w(), 1e-300);
  const double angle = 2.0 * std::atan2(s, q.w());
  return angle / s * u;
}

/// q or -q, whichever has w >= 0 (docs/conventions.md: written quaternions have w >= 0).
inline Quat positiveW(const Quat& q) {
  return q.w() < 0.0 ? Quat(-q.w(), -q.x(), -q.y(), -q.z()) : q;
}

/// Angle [rad] of the rotation that takes a to b, in [0, pi] (sign-invariant).
inline double rotationAngle(const Quat& a, const Quat& b) {
  const double d = std::abs(a.normalized().dot(b.normalized()));
  return 2.0 * std::acos(std::min(1.0, d));
}

inline constexpr double kDegPerRad = 180.0 / 3.14159265358979323846;
inline constexpr double kRadPerDeg = 3.14159265358979323846 / 180.0;
inline constexpr double kPi = 3.14159265358979323846;

}  // namespace jointkin
