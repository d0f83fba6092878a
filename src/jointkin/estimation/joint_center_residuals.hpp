// jointkin: the residuals of the joint-centre problem (Ceres cost functions).
#pragma once

#include <ceres/sized_cost_function.h>

#include "jointkin/math/quaternion.hpp"

namespace jointkin {

// Residual of one sample (Seel et al. 2012, eq. 5 in our sign), with the
// accelerometer biases b_i as optional unknowns:
//   e = |a1 - b1 + K1 r1| - |a2 - b2 + K2 r2|          [m/s^2]
// Jacobians (u_i = unit vector of a_i - b_i + K_i r_i):
//   de/dr1 = u1^T K1,  de/db1 = -u1^T,  de/dr2 = -u2^T K2,  de/db2 = u2^T
// Parameters: r1, r2 [m] in S1, S2; b1, b2 [m/s^2] in S1, S2. Unweighted:
// both norms carry the same accelerometer noise; the robust loss handles
// outliers.
class NormDifferenceResidual final : public ceres::SizedCostFunction<1, 3, 3, 3, 3> {
 public:
  NormDifferenceResidual(const Vec3& a1, const Mat3& K1, const Vec3& a2, const Mat3& K2)
      : a1_(a1), a2_(a2), K1_(K1), K2_(K2) {}

  bool Evaluate(double const* const* params, double* residuals, double** jacobians) const override {
    const Eigen::Map<const Vec3> r1(params[0]), r2(params[1]), b1(params[2]), b2(params[3]);
    const Vec3 e1 = a1_ - b1 + K1_ * r1, e2 = a2_ - b2 + K2_ * r2;
    const double n1 = e1.norm(), n2 = e2.norm();
    residuals[0] = n1 - n2;
    if (jacobians) {
      constexpr double kTiny = 1e-12;  // a norm of exactly 0 has no direction
      const Eigen::RowVector3d u1 =
          n1 > kTiny ? Eigen::RowVector3d(e1.transpose() / n1) : Eigen::RowVector3d::Zero();
      const Eigen::RowVector3d u2 =
          n2 > kTiny ? Eigen::RowVector3d(e2.transpose() / n2) : Eigen::RowVector3d::Zero();
      using RowMap = Eigen::Map<Eigen::RowVector3d>;
      if (jacobians[0]) RowMap(jacobians[0], 3) = u1 * K1_;
      if (jacobians[1]) RowMap(jacobians[1], 3) = -u2 * K2_;
      if (jacobians[2]) RowMap(jacobians[2], 3) = -u1;
      if (jacobians[3]) RowMap(jacobians[3], 3) = u2;
    }
    return true;
  }

 private:
  const Vec3 a1_, a2_;
  const Mat3 K1_, K2_;
};

}  // namespace jointkin
