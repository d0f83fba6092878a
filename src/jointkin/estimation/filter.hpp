// jointkin: Filt.-algorithm 1 of the paper, a multiplicative EKF over the
// 6-D orientation deviation of both sensors.
//
// State: q~_GS1, q~_GS2 (the linearisation points) and the covariance P of
// eta = [eta_1; eta_2] in R^6, with LEFT deviations expressed in G:
//   R_GSi = exp([eta_i x]) R~_GSi.
// With deviations in G the gyro step R_t = R_t-1 Exp(phi) carries eta over
// unchanged, so (paper step 6)
//   F = I_6,   G = blockdiag(R~_GS1 T, R~_GS2 T),   Q = blockdiag(s_w1^2 I, s_w2^2 I)
//   G Q G^T = T^2 blockdiag(s_w1^2 I, s_w2^2 I)   (isotropic: R~ drops out).
// (With body-frame deviations, R = R~ (I + [eta x]) as the paper writes, F is
// the transpose of the step rotation, not I.)
// Measurement (paper eq. 4, 6, 7 in left form), u_i = R~_GSi a_jc,i:
//   y = 0 - (u_1 - u_2),   H = [ -[u_1 x]   [u_2 x] ],   R = s_link^2 I_3
// An innovation whose Mahalanobis length d exceeds kHuber is down-weighted
// (R scaled by d / kHuber, Huber's weight), so impacts do not yank the state.
// Relinearisation (steps 12-13): q~_i <- exp(eta_i) q~_i, and
//   P <- J P J^T,  J = blockdiag(I + 1/2 [eta_i x]),
// the first-order map of the old deviation onto the new linearisation point.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "jointkin/estimation/link_model.hpp"

namespace jointkin {

using Mat6 = Eigen::Matrix<double, 6, 6>;

struct FilterOptions {
  double link_sigma = 0.5;  ///< link noise std [m/s^2]
  double gyr_noise1 = 0.0, gyr_noise2 = 0.0;  ///< gyro noise std [rad/s]; 0 = from the trial
  double init_sigma1 = 1e-3;  ///< initial std of eta_1 [rad] (fixes the free global rotation)
  double init_sigma2 = 0.3;   ///< initial std of eta_2 [rad] (relative orientation unknown)
  double huber_k = 3.0;       ///< innovation gate, Mahalanobis units; <= 0 = off
};

/// The filter itself, one sample at a time (offline and online share it).
class JointOrientationFilter {
 public:
  JointOrientationFilter(const FilterOptions& options, double dt, const Quat& q_GS1,
                         const Quat& q_GS2, const Mat6& P0);

  /// Time update with the step rotations exp(phi_i) of the sample interval
  /// (forward: q <- q dq; backward: q <- q dq*).
  void predict(const Quat& dq1, const Quat& dq2, bool backward = false);
  /// Measurement update with the joint-centre accelerations of this sample.
  void update(const Vec3& a1, const Vec3& a2);

  const Quat& q_GS1() const { return q1_; }
  const Quat& q_GS2() const { return q2_; }
  const Mat6& covariance() const { return P_; }
  /// 1-sigma of the relative orientation about the S1 axes [rad].
  Vec3 relativeSigma() const;
  /// Normalised innovation squared of the last update (expect ~3).
  double lastNis() const { return last_nis_; }
  std::size_t downweighted() const { return downweighted_; }

 private:
  FilterOptions opt_;
  double q_var1_, q_var2_;  // T^2 s_w^2 per step [rad^2]
  Quat q1_, q2_;
  Mat6 P_;
  double last_nis_ = 0.0;
  std::size_t downweighted_ = 0;
};

struct FilterRun {
  std::vector<Quat> q_GS1, q_GS2;
  std::vector<Vec3> sigma_rel;  ///< relativeSigma() per sample [rad]
  double mean_nis = 0.0;
  std::size_t downweighted = 0;
};

/// Runs the filter over all samples. Forward from (q_GS1, q_GS2, P0), or
/// backward from the last sample.
FilterRun runFilter(const LinkInputs& in, const FilterOptions& options, const Quat& q_GS1,
                    const Quat& q_GS2, const Mat6& P0, bool backward = false);

/// Initial covariance from the options.
Mat6 initialCovariance(const FilterOptions& options);

}  // namespace jointkin
