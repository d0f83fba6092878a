// jointkin: SO(3) Jacobians for rotation-vector residuals.
//
// Left (global-frame) perturbations throughout: R = exp([eta x]) R~, the
// convention of ceres::QuaternionManifold (Plus(x, d) = [cos|d|, sin|d| d/|d|] x,
// i.e. a left multiplication by the rotation of vector 2d).
#pragma once

#include <cmath>

#include "jointkin/math/quaternion.hpp"

namespace jointkin {

/// Inverse of the left Jacobian of SO(3) at phi [rad]:
///   Jl^-1(phi) = I - 1/2 [phi x] + (1/th^2 - (1 + cos th) / (2 th sin th)) [phi x]^2
/// (e.g. Barfoot, "State Estimation for Robotics", eq. 7.94). d Log(exp(d) R)
/// / d d at d = 0 equals Jl^-1(Log R).
inline Mat3 leftJacobianInverse(const Vec3& phi) {
  const double th = phi.norm();
  const Mat3 W = skew(phi);
  double c;
  if (th < 1e-4) {
    c = 1.0 / 12.0 + th * th / 720.0;
  } else {
    c = 1.0 / (th * th) - (1.0 + std::cos(th)) / (2.0 * th * std::sin(th));
  }
  return Mat3::Identity() - 0.5 * W + c * W * W;
}

/// Right Jacobian of SO(3): Exp(phi + d) ~ Exp(phi) Exp(Jr(phi) d),
///   Jr(phi) = I - (1 - cos th)/th^2 [phi x] + (th - sin th)/th^3 [phi x]^2.
inline Mat3 rightJacobian(const Vec3& phi) {
  const double th = phi.norm();
  const Mat3 W = skew(phi);
  double a, b;
  if (th < 1e-4) {
    a = 0.5 - th * th / 24.0;
    b = 1.0 / 6.0 - th * th / 120.0;
  } else {
    a = (1.0 - std::cos(th)) / (th * th);
    b = (th - std::sin(th)) / (th * th * th);
  }
  return Mat3::Identity() - a * W + b * W * W;
}

/// Inverse of the right Jacobian: Jr^-1(phi) = Jl^-1(-phi).
inline Mat3 rightJacobianInverse(const Vec3& phi) { return leftJacobianInverse(-phi); }

/// The 4x3 Jacobian of ceres::QuaternionManifold::Plus at delta = 0 for a
/// w-first unit quaternion q: d(exp(d) q)/dd = [ -x -y -z ; w z -y ; -z w x ; y -x w ]
/// (rows w, x, y, z). Its columns are orthonormal.
inline Eigen::Matrix<double, 4, 3> quaternionPlusJacobian(const Quat& q) {
  Eigen::Matrix<double, 4, 3> J;
  const double w = q.w(), x = q.x(), y = q.y(), z = q.z();
  J << -x, -y, -z,  //
      w, z, -y,     //
      -z, w, x,     //
      y, -x, w;
  return J;
}

/// Converts the Jacobian of a residual with respect to the left rotation
/// vector eta (R -> exp(eta) R) into the row-major Jacobian with respect to
/// the ambient w-first quaternion, such that Ceres' product with the
/// manifold's PlusJacobian P gives back d(residual)/d(delta) = 2 J_eta
/// (delta = eta / 2, and P^T P = I).
template <int Rows>
inline void ambientFromLeftJacobian(const Eigen::Matrix<double, Rows, 3>& J_eta, const Quat& q,
                                    double* out) {
  Eigen::Map<Eigen::Matrix<double, Rows, 4, Eigen::RowMajor>> J(out);
  J = 2.0 * J_eta * quaternionPlusJacobian(q).transpose();
}

}  // namespace jointkin
