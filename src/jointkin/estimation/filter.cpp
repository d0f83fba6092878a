#include "jointkin/estimation/filter.hpp"

#include <Eigen/Geometry>
#include <Eigen/LU>

#include "jointkin/estimation/initial_alignment.hpp"

namespace jointkin {

namespace {

/// Row-wise cross products: row i of the result is X.row(i) x u. (X [u x]^T
/// in matrix form, at a third of the flops of the 12x3 by 3x3 product.)
template <typename Derived>
Eigen::Matrix<double, 12, 3> rowsCross(const Eigen::MatrixBase<Derived>& X, const Vec3& u) {
  Eigen::Matrix<double, 12, 3> out;
  out.col(0) = X.col(1) * u.z() - X.col(2) * u.y();
  out.col(1) = X.col(2) * u.x() - X.col(0) * u.z();
  out.col(2) = X.col(0) * u.y() - X.col(1) * u.x();
  return out;
}

}  // namespace

Mat12 initialCovariance(const FilterOptions& o) {
  Mat12 P = Mat12::Zero();
  P.block<3, 3>(0, 0).diagonal().setConstant(o.init_sigma1 * o.init_sigma1);
  P.block<3, 3>(3, 3).diagonal().setConstant(o.init_sigma2 * o.init_sigma2);
  if (o.estimate_bias) {
    P.block<6, 6>(6, 6).diagonal().setConstant(o.init_bias_sigma * o.init_bias_sigma);
  }
  return P;
}

JointOrientationFilter::JointOrientationFilter(const FilterOptions& options, double dt,
                                               const Quat& q_GS1, const Quat& q_GS2,
                                               const Mat12& P0, const Vec3& b1, const Vec3& b2)
    : opt_(options),
      dt_(dt),
      q_var1_(dt * dt * options.gyr_noise1 * options.gyr_noise1),
      q_var2_(dt * dt * options.gyr_noise2 * options.gyr_noise2),
      b_var_(options.estimate_bias ? dt * options.bias_random_walk * options.bias_random_walk
                                   : 0.0),
      q1_(q_GS1.normalized()),
      q2_(q_GS2.normalized()),
      b1_(b1),
      b2_(b2),
      P_(P0) {}

void JointOrientationFilter::predict(const Vec3& phi1, const Vec3& phi2, bool backward) {
  const double sign = backward ? -1.0 : 1.0;
  q1_ = (q1_ * quatExp(sign * (phi1 - dt_ * b1_))).normalized();
  q2_ = (q2_ * quatExp(sign * (phi2 - dt_ * b2_))).normalized();
  R1_ = q1_.toRotationMatrix();  // also the update's linearisation point
  R2_ = q2_.toRotationMatrix();
  rotations_valid_ = true;
  if (opt_.estimate_bias) {
    // P <- F P F^T with F = [I Gb; 0 I], Gb = blockdiag(G1, G2), G_i = -s T R_i:
    //   A += Gb B^T + B Gb^T + Gb C Gb^T,  B += Gb C   (A = P_xx, B = P_xb, C = P_bb)
    // Gb is applied block-wise (3 rows at a time).
    const Mat3 G1 = -sign * dt_ * R1_, G2 = -sign * dt_ * R2_;
    auto applyGb = [&](const Mat6& X) {
      Mat6 Y;
      Y.topRows<3>() = G1.lazyProduct(X.topRows<3>());
      Y.bottomRows<3>() = G2.lazyProduct(X.bottomRows<3>());
      return Y;
    };
    // With D = B^T + 1/2 (Gb C)^T (C symmetric): Gb B^T + B Gb^T + Gb C Gb^T
    // = Gb D + (Gb D)^T, two block products instead of three.
    const Mat6 GC = applyGb(P_.bottomRightCorner<6, 6>());
    const Mat6 D = P_.topRightCorner<6, 6>().transpose() + 0.5 * GC.transpose();
    const Mat6 E = applyGb(D);
    P_.topLeftCorner<6, 6>() += E + E.transpose();
    P_.topRightCorner<6, 6>() += GC;
    P_.bottomLeftCorner<6, 6>() = P_.topRightCorner<6, 6>().transpose();
    P_.block<6, 6>(6, 6).diagonal().array() += b_var_;
  }
  P_.block<3, 3>(0, 0).diagonal().array() += q_var1_;
  P_.block<3, 3>(3, 3).diagonal().array() += q_var2_;
}

void JointOrientationFilter::update(const Vec3& a1, const Vec3& a2) {
  Mat3 J1, J2;
  if (!rotations_valid_) {
    R1_ = q1_.toRotationMatrix();
    R2_ = q2_.toRotationMatrix();
  }
  rotations_valid_ = false;  // q1_, q2_ change below
  const Vec3 e = linkResidual(R1_, a1, R2_, a2, &J1, &J2);
  Eigen::Matrix<double, 3, 6> H;  // the bias columns of H are zero
  H << J1, J2;
  const Vec3 y = -e;
  // P H^T with H = [-[u1 x], [u2 x]], u_i = R_i a_i (linkResidual): row i of
  // P[:, 0:3] [u1 x] is P(i, 0:3) x u1 (the bias columns of H are zero).
  const Eigen::Matrix<double, 12, 3> PHt =
      rowsCross(P_.leftCols<3>(), R1_ * a1) - rowsCross(P_.middleCols<3>(3), R2_ * a2);
  const double r = opt_.link_sigma * opt_.link_sigma;
  Mat3 S = H.lazyProduct(PHt.topRows<6>());
  S.diagonal().array() += r;
  Mat3 Sinv = S.inverse();  // closed form for 3x3 (S is positive definite)
  last_nis_ = y.dot(Sinv * y);
  const double d = std::sqrt(std::max(0.0, last_nis_));
  if (opt_.huber_k > 0.0 && d > opt_.huber_k) {
    // Huber weight k/d on the measurement: its variance grows by d/k.
    S.diagonal().array() += r * (d / opt_.huber_k - 1.0);
    Sinv = S.inverse();
    ++downweighted_;
  }
  const Eigen::Matrix<double, 12, 3> K = PHt.lazyProduct(Sinv);
  const Eigen::Matrix<double, 12, 1> dx = K * y;
  P_ -= PHt.lazyProduct(K.transpose());  // = K S K^T, as K = P H^T S^-1
  const Vec3 eta1 = dx.segment<3>(0), eta2 = dx.segment<3>(3);
  q1_ = (quatExp(eta1) * q1_).normalized();
  q2_ = (quatExp(eta2) * q2_).normalized();
  if (opt_.estimate_bias) {
    b1_ += dx.segment<3>(6);
    b2_ += dx.segment<3>(9);
  }
  // Reset: P <- J P J^T with J = I + M, M = 1/2 blockdiag([eta_1 x], [eta_2 x], 0, 0),
  // to first order P + M P + (M P)^T: the dropped M P M^T is O(|eta|^2) ~ 1e-8
  // relative for the per-sample corrections of a filter.
  // P M^T: columns 0..2 are P[:, 0:3] (1/2 [eta_1 x])^T, row-wise 1/2 eta_1 x P(i, 0:3).
  Eigen::Matrix<double, 12, 6> PMt;
  PMt.leftCols<3>() = -0.5 * rowsCross(P_.leftCols<3>(), eta1);
  PMt.rightCols<3>() = -0.5 * rowsCross(P_.middleCols<3>(3), eta2);
  P_.leftCols<6>() += PMt;
  P_.topRows<6>() += PMt.transpose();
  // Symmetrise: the upper triangle from the lower (no temporary; both
  // triangles hold the same values up to rounding).
  P_.triangularView<Eigen::StrictlyUpper>() = P_.transpose();
}

void JointOrientationFilter::relock(const Mat3& C) {
  q2_ = (Quat(C) * q2_).normalized();
  rotations_valid_ = false;
  // The window's Kabsch lands within some degrees of the truth: sensor 2's
  // deviation gets an uncertainty of at least 0.3 rad (17 deg) to converge
  // from there, and the gyro-bias corrections (learnt while the lock was
  // lost) their initial one; the correlations are dropped.
  const double s2 = std::max(opt_.init_sigma2, 0.3);
  P_.middleRows<3>(3).setZero();
  P_.middleCols<3>(3).setZero();
  P_.block<3, 3>(3, 3).diagonal().setConstant(s2 * s2);
  if (opt_.estimate_bias) {
    P_.bottomRows<6>().setZero();
    P_.rightCols<6>().setZero();
    P_.block<6, 6>(6, 6).diagonal().setConstant(opt_.init_bias_sigma * opt_.init_bias_sigma);
  }
}

LockMonitor::LockMonitor(double dt, const LockOptions& options)
    : opt_(options), window_(std::max<std::size_t>(10, static_cast<std::size_t>(options.window_s / dt))) {}

std::optional<Mat3> LockMonitor::push(double nis, const Vec3& u1, const Vec3& u2) {
  pairs_.emplace_back(u1, u2);
  nis_.push_back(nis);
  nis_sum_ += nis;
  if (nis_.size() > window_) {
    nis_sum_ -= nis_.front();
    nis_.pop_front();
    pairs_.pop_front();
  }
  if (nis_.size() < window_) return std::nullopt;
  window_nis_ = nis_sum_ / static_cast<double>(nis_.size());
  if (!(window_nis_ > opt_.nis_lost)) return std::nullopt;
  Mat3 B = Mat3::Zero();
  Vec3 m1 = Vec3::Zero(), m2 = Vec3::Zero();
  for (const auto& [a, b] : pairs_) {
    B += a * b.transpose();
    m1 += a;
    m2 += b;
  }
  double spread = 0.0;
  Mat3 C = kabschRotation(B, &spread);
  // One direction only (e.g. still): the tilt that maps the mean u2 onto u1.
  if (spread < 0.05) C = Quat::FromTwoVectors(m2, m1).toRotationMatrix();
  const double angle = Eigen::AngleAxisd(C).angle();
  pairs_.clear();
  nis_.clear();
  nis_sum_ = 0.0;
  if (angle < opt_.min_angle_deg * kRadPerDeg) return std::nullopt;
  ++relocks_;
  return C;
}

Vec3 JointOrientationFilter::relativeSigma() const {
  // q_S1S2 = q_GS1* q_GS2: its deviation in G is eta_2 - eta_1; in S1
  // coordinates R_S1G (eta_2 - eta_1).
  const Mat3 C = P_.topLeftCorner<3, 3>() + P_.bottomRightCorner<3, 3>() -
                 P_.topRightCorner<3, 3>() - P_.bottomLeftCorner<3, 3>();
  const Mat3 R = q1_.toRotationMatrix();
  // diag(R^T C R)_i = r_i^T C r_i, r_i the columns of R.
  return (R.array() * (C * R).array()).colwise().sum().transpose().cwiseMax(0.0).cwiseSqrt();
}

FilterRun runFilter(const LinkInputs& in, const FilterOptions& options, const Quat& q_GS1,
                    const Quat& q_GS2, const Mat12& P0, bool backward, const Vec3& b1,
                    const Vec3& b2) {
  const std::size_t n = in.size();
  FilterRun run;
  run.q_GS1.resize(n);
  run.q_GS2.resize(n);
  run.sigma_rel.resize(n);
  if (n == 0) return run;
  JointOrientationFilter f(options, in.dt, q_GS1, q_GS2, P0, b1, b2);
  LockMonitor lock(in.dt);
  double nis = 0.0;
  for (std::size_t j = 0; j < n; ++j) {
    const std::size_t k = backward ? n - 1 - j : j;
    if (j > 0) {
      // Forward: the step (k-1 -> k) is dq[k]; backward: (k+1 -> k) undoes dq[k+1].
      if (backward) {
        f.predict(in.phi1[k + 1], in.phi2[k + 1], true);
      } else {
        f.predict(in.phi1[k], in.phi2[k]);
      }
    }
    const auto c = static_cast<Eigen::Index>(k);
    f.update(in.a1.col(c), in.a2.col(c));
    nis += f.lastNis();
    const Vec3 a1 = in.a1.col(c), a2 = in.a2.col(c);
    if (auto C = lock.push(f.lastNis(), f.lastR1() * a1, f.lastR2() * a2)) {
      f.relock(*C);
      run.relock_samples.push_back(k);
    }
    run.q_GS1[k] = f.q_GS1();
    run.q_GS2[k] = f.q_GS2();
    run.sigma_rel[k] = f.relativeSigma();
  }
  run.mean_nis = nis / static_cast<double>(n);
  run.bias_correction1 = f.biasCorrection1();
  run.bias_correction2 = f.biasCorrection2();
  run.final_covariance = f.covariance();
  run.downweighted = f.downweighted();
  return run;
}

}  // namespace jointkin
