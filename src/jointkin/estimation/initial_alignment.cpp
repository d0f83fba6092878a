#include "jointkin/estimation/initial_alignment.hpp"

#include <Eigen/SVD>
#include <cmath>

namespace jointkin {

Quat tiltFromGravity(const Vec3& acc) {
  return Quat::FromTwoVectors(acc.normalized(), Vec3::UnitZ()).normalized();
}

Mat3 kabschRotation(const Mat3& B, double* second_ratio) {
  const Eigen::JacobiSVD<Mat3> svd(B, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Mat3 D = Mat3::Identity();
  D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1.0 : 1.0;
  if (second_ratio) {
    const double s1 = svd.singularValues()[0];
    *second_ratio = s1 > 0.0 ? svd.singularValues()[1] / s1 : 0.0;
  }
  return svd.matrixU() * D * svd.matrixV().transpose();
}

InitialAlignment initialAlignment(const ImuTrial& trial, const LinkInputs& in,
                                  const std::optional<StillStats>& still, double window_s) {
  InitialAlignment out;
  const std::size_t n = trial.size();
  Vec3 g1, g2;
  std::size_t start = 0;
  if (still) {
    g1 = still->s1.acc_mean;
    g2 = still->s2.acc_mean;
    start = still->period.end;
  } else {
    const auto m = std::min<Eigen::Index>(static_cast<Eigen::Index>(n),
                                          std::max<Eigen::Index>(1, std::lround(trial.rate_hz)));
    g1 = trial.acc1.leftCols(m).rowwise().mean();
    g2 = trial.acc2.leftCols(m).rowwise().mean();
  }
  out.q_GS1 = tiltFromGravity(g1);
  out.q_GS2 = tiltFromGravity(g2);
  const std::size_t stop =
      std::min(n, start + static_cast<std::size_t>(std::lround(window_s * trial.rate_hz)));
  out.first_sample = start;
  out.last_sample = stop;
  if (stop < start + 10) return out;

  // Strapdown integration from sample 0 through the window, both sensors.
  Quat q1 = out.q_GS1, q2 = out.q_GS2;
  Mat3 B = Mat3::Zero();  // sum of u1 u2^T
  std::vector<std::pair<Vec3, Vec3>> pairs;
  pairs.reserve(stop - start);
  for (std::size_t k = 1; k < stop; ++k) {
    q1 = (q1 * in.dq1[k]).normalized();
    q2 = (q2 * in.dq2[k]).normalized();
    if (k < start) continue;
    const auto c = static_cast<Eigen::Index>(k);
    const Vec3 u1 = q1 * Vec3(in.a1.col(c)), u2 = q2 * Vec3(in.a2.col(c));
    B += u1 * u2.transpose();
    pairs.emplace_back(u1, u2);
  }
  const Mat3 C = kabschRotation(B);
  out.q_GS2 = (Quat(C) * out.q_GS2).normalized();
  double sum = 0.0;
  for (const auto& [u1, u2] : pairs) sum += (u1 - C * u2).squaredNorm();
  out.residual_rms = std::sqrt(sum / static_cast<double>(pairs.size()));
  return out;
}

}  // namespace jointkin
