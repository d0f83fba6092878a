// jointkin: the joint-centre acceleration seen from one sensor (paper eq. 5,
// with r pointing from the sensor to the joint centre, docs/conventions.md):
//
//   a_jc,S = y_a + K r,   K = [w x]^2 + [dw x]
//
// y_a: specific force [m/s^2], w: angular rate [rad/s], dw: angular
// acceleration [rad/s^2], r [m]; all in the sensor frame S.
#pragma once

#include <Eigen/Core>

#include "jointkin/math/quaternion.hpp"

namespace jointkin {

/// K r = w x (w x r) + dw x r, without forming K.
inline Vec3 leverTerm(const Vec3& w, const Vec3& dw, const Vec3& r) {
  return w.cross(w.cross(r)) + dw.cross(r);
}

/// The 3x3 matrix K = [w x]^2 + [dw x].
inline Mat3 leverMatrix(const Vec3& w, const Vec3& dw) {
  const Mat3 W = skew(w);
  return W * W + skew(dw);
}

/// a_jc for every sample: acc + K r (3xN).
inline Eigen::Matrix3Xd jointCenterAccel(const Eigen::Matrix3Xd& acc, const Eigen::Matrix3Xd& gyr,
                                         const Eigen::Matrix3Xd& dgyr, const Vec3& r) {
  Eigen::Matrix3Xd a(3, acc.cols());
  for (Eigen::Index k = 0; k < acc.cols(); ++k) {
    a.col(k) = acc.col(k) + leverTerm(gyr.col(k), dgyr.col(k), r);
  }
  return a;
}

}  // namespace jointkin
