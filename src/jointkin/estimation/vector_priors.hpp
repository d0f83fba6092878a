// jointkin: priors on 3-vector parameter blocks (sensor biases), shared by
// the joint-centre fit and the smoother.
#pragma once

#include <ceres/sized_cost_function.h>

#include <Eigen/Core>

namespace jointkin {

// Zero-mean prior:  e = b / sigma                                [unitless]
class ZeroMeanPrior final : public ceres::SizedCostFunction<3, 3> {
 public:
  explicit ZeroMeanPrior(double sigma) : inv_(1.0 / sigma) {}
  bool Evaluate(double const* const* p, double* residuals, double** jacobians) const override {
    for (int i = 0; i < 3; ++i) residuals[i] = inv_ * p[0][i];
    if (jacobians && jacobians[0]) {
      Eigen::Map<Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> J(jacobians[0]);
      J = inv_ * Eigen::Matrix3d::Identity();
    }
    return true;
  }

 private:
  const double inv_;
};

// Random-walk step between consecutive values:
//   e = (b[j] - b[j-1]) / sigma                                  [unitless]
class RandomWalkStep final : public ceres::SizedCostFunction<3, 3, 3> {
 public:
  explicit RandomWalkStep(double sigma) : inv_(1.0 / sigma) {}
  bool Evaluate(double const* const* p, double* residuals, double** jacobians) const override {
    for (int i = 0; i < 3; ++i) residuals[i] = inv_ * (p[1][i] - p[0][i]);
    if (jacobians) {
      using M = Eigen::Map<Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>;
      if (jacobians[0]) M{jacobians[0]} = -inv_ * Eigen::Matrix3d::Identity();
      if (jacobians[1]) M{jacobians[1]} = inv_ * Eigen::Matrix3d::Identity();
    }
    return true;
  }

 private:
  const double inv_;
};

}  // namespace jointkin
