#include "jointkin/estimation/filter.hpp"

#include <Eigen/Cholesky>

namespace jointkin {

Mat6 initialCovariance(const FilterOptions& o) {
  Mat6 P = Mat6::Zero();
  P.topLeftCorner<3, 3>().diagonal().setConstant(o.init_sigma1 * o.init_sigma1);
  P.bottomRightCorner<3, 3>().diagonal().setConstant(o.init_sigma2 * o.init_sigma2);
  return P;
}

JointOrientationFilter::JointOrientationFilter(const FilterOptions& options, double dt,
                                               const Quat& q_GS1, const Quat& q_GS2,
                                               const Mat6& P0)
    : opt_(options),
      q_var1_(dt * dt * options.gyr_noise1 * options.gyr_noise1),
      q_var2_(dt * dt * options.gyr_noise2 * options.gyr_noise2),
      q1_(q_GS1.normalized()),
      q2_(q_GS2.normalized()),
      P_(P0) {}

void JointOrientationFilter::predict(const Quat& dq1, const Quat& dq2, bool backward) {
  if (backward) {
    q1_ = (q1_ * dq1.conjugate()).normalized();
    q2_ = (q2_ * dq2.conjugate()).normalized();
  } else {
    q1_ = (q1_ * dq1).normalized();
    q2_ = (q2_ * dq2).normalized();
  }
  P_.topLeftCorner<3, 3>().diagonal().array() += q_var1_;
  P_.bottomRightCorner<3, 3>().diagonal().array() += q_var2_;
}

void JointOrientationFilter::update(const Vec3& a1, const Vec3& a2) {
  Mat3 J1, J2;
  const Vec3 e = linkResidual(q1_.toRotationMatrix(), a1, q2_.toRotationMatrix(), a2, &J1, &J2);
  Eigen::Matrix<double, 3, 6> H;
  H << J1, J2;
  const Vec3 y = -e;
  const Eigen::Matrix<double, 6, 3> PHt = P_ * H.transpose();
  const double r = opt_.link_sigma * opt_.link_sigma;
  Mat3 S = H * PHt;
  S.diagonal().array() += r;
  Eigen::LDLT<Mat3> ldlt(S);
  last_nis_ = y.dot(ldlt.solve(y));
  const double d = std::sqrt(std::max(0.0, last_nis_));
  if (opt_.huber_k > 0.0 && d > opt_.huber_k) {
    // Huber weight k/d on the measurement: its variance grows by d/k.
    S.diagonal().array() += r * (d / opt_.huber_k - 1.0);
    ldlt.compute(S);
    ++downweighted_;
  }
  const Eigen::Matrix<double, 6, 3> K = ldlt.solve(PHt.transpose()).transpose();
  const Eigen::Matrix<double, 6, 1> eta = K * y;
  // Joseph-free form, then symmetrised: P - K S K^T.
  Mat6 P = P_ - K * S * K.transpose();
  const Vec3 eta1 = eta.head<3>(), eta2 = eta.tail<3>();
  q1_ = (quatExp(eta1) * q1_).normalized();
  q2_ = (quatExp(eta2) * q2_).normalized();
  Mat6 J = Mat6::Identity();
  J.topLeftCorner<3, 3>() += 0.5 * skew(eta1);
  J.bottomRightCorner<3, 3>() += 0.5 * skew(eta2);
  P_ = J * P * J.transpose();
  P_ = 0.5 * (P_ + P_.transpose()).eval();
}

Vec3 JointOrientationFilter::relativeSigma() const {
  // q_S1S2 = q_GS1* q_GS2: its deviation in G is eta_2 - eta_1; in S1
  // coordinates R_S1G (eta_2 - eta_1).
  const Mat3 C = P_.topLeftCorner<3, 3>() + P_.bottomRightCorner<3, 3>() -
                 P_.topRightCorner<3, 3>() - P_.bottomLeftCorner<3, 3>();
  const Mat3 R = q1_.toRotationMatrix();
  return (R.transpose() * C * R).diagonal().cwiseMax(0.0).cwiseSqrt();
}

FilterRun runFilter(const LinkInputs& in, const FilterOptions& options, const Quat& q_GS1,
                    const Quat& q_GS2, const Mat6& P0, bool backward) {
  const std::size_t n = in.size();
  FilterRun run;
  run.q_GS1.resize(n);
  run.q_GS2.resize(n);
  run.sigma_rel.resize(n);
  if (n == 0) return run;
  JointOrientationFilter f(options, in.dt, q_GS1, q_GS2, P0);
  double nis = 0.0;
  for (std::size_t j = 0; j < n; ++j) {
    const std::size_t k = backward ? n - 1 - j : j;
    if (j > 0) {
      // Forward: the step (k-1 -> k) is dq[k]; backward: (k+1 -> k) undoes dq[k+1].
      if (backward) {
        f.predict(in.dq1[k + 1], in.dq2[k + 1], true);
      } else {
        f.predict(in.dq1[k], in.dq2[k]);
      }
    }
    const auto c = static_cast<Eigen::Index>(k);
    f.update(in.a1.col(c), in.a2.col(c));
    nis += f.lastNis();
    run.q_GS1[k] = f.q_GS1();
    run.q_GS2[k] = f.q_GS2();
    run.sigma_rel[k] = f.relativeSigma();
  }
  run.mean_nis = nis / static_cast<double>(n);
  run.downweighted = f.downweighted();
  return run;
}

}  // namespace jointkin
