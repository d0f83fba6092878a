// jointkin: Filt.-algorithm 1 of the paper, a multiplicative EKF over the
// orientation deviation of both sensors, extended by a correction of each
// sensor's gyro bias (the bias removed in preprocessing is only as good as the
// still start, and it drifts).
//
// State: q~_GS1, q~_GS2 (linearisation points), bias corrections b_1, b_2
// [rad/s] (sensor frames), and the covariance P of
// x = [eta_1; eta_2; db_1; db_2] in R^12, with LEFT orientation deviations
// expressed in G: R_GSi = exp([eta_i x]) R~_GSi.
// Time update (paper steps 5-6), forward: q_i <- q_i Exp(phi_i - T b_i).
// With deviations in G the step carries eta over unchanged, and a bias error
// db rotates by -T db in the body frame, i.e. -T R~_GSi db in G:
//   F = [ I_6  Gb ; 0  I_6 ],   Gb = blockdiag(-T R~_GS1, -T R~_GS2)
//   Q = blockdiag(T^2 s_w1^2 I, T^2 s_w2^2 I, T s_rw^2 I, T s_rw^2 I)
// (the gyro noise enters as G Q G^T with G = blockdiag(R~ T): isotropic, R~
// drops out). Backward passes use q_i <- q_i Exp(-(phi_i - T b_i)) and +T R~.
// (With body-frame deviations, R = R~ (I + [eta x]) as the paper writes, F
// is the transposed step rotation, not I.)
// Measurement (paper eq. 4, 6, 7 in left form), u_i = R~_GSi a_jc,i:
//   y = 0 - (u_1 - u_2),   H = [ -[u_1 x]   [u_2 x]   0   0 ],   R = s_link^2 I_3
// An innovation whose Mahalanobis length d exceeds kHuber is down-weighted
// (R scaled by d / kHuber, Huber's weight), so impacts do not yank the state.
// Relinearisation (steps 12-13): q~_i <- exp(eta_i) q~_i, b_i <- b_i + db_i,
//   P <- J P J^T,  J = blockdiag(I + 1/2 [eta_1 x], I + 1/2 [eta_2 x], I, I),
// the first-order map of the old deviation onto the new linearisation point
// (applied to first order in eta).
#pragma once

#include <Eigen/Core>
#include <deque>
#include <optional>
#include <vector>

#include "jointkin/estimation/link_model.hpp"

namespace jointkin {

using Mat6 = Eigen::Matrix<double, 6, 6>;
using Mat12 = Eigen::Matrix<double, 12, 12>;

struct FilterOptions {
  /// Link noise std [m/s^2]. 0.2: the robust spread of the link residuals
  /// that the smoother finds on recorded body-worn data (0.18-0.20 m/s^2 on
  /// the dfjimu sets); lower values converge faster on clean data.
  double link_sigma = 0.2;
  double gyr_noise1 = 0.0, gyr_noise2 = 0.0;  ///< gyro noise std [rad/s]; 0 = from the trial
  double init_sigma1 = 1e-3;  ///< initial std of eta_1 [rad] (fixes the free global rotation)
  double init_sigma2 = 0.3;   ///< initial std of eta_2 [rad] (relative orientation unknown)
  double huber_k = 3.0;       ///< innovation gate, Mahalanobis units; <= 0 = off
  /// Estimate the gyro-bias corrections; false = keep the still-start bias.
  bool estimate_bias = true;
  double init_bias_sigma = 0.005;  ///< initial std of db_i [rad/s]
  double bias_random_walk = 1e-4;  ///< [rad/s/sqrt(s)]
};

/// The filter itself, one sample at a time (offline and online share it).
class JointOrientationFilter {
 public:
  JointOrientationFilter(const FilterOptions& options, double dt, const Quat& q_GS1,
                         const Quat& q_GS2, const Mat12& P0, const Vec3& b1 = Vec3::Zero(),
                         const Vec3& b2 = Vec3::Zero());

  /// Time update with the step rotations phi_i of the sample interval [rad]
  /// (bias-corrected in preprocessing; the filter's own correction is applied
  /// here). Forward: q <- q Exp(phi - T b); backward: q <- q Exp(-(phi - T b)).
  void predict(const Vec3& phi1, const Vec3& phi2, bool backward = false);
  /// Measurement update with the joint-centre accelerations of this sample.
  void update(const Vec3& a1, const Vec3& a2);

  const Quat& q_GS1() const { return q1_; }
  const Quat& q_GS2() const { return q2_; }
  const Vec3& biasCorrection1() const { return b1_; }
  const Vec3& biasCorrection2() const { return b2_; }
  const Mat12& covariance() const { return P_; }
  /// Re-lock: sensor 2's orientation turned by C in G (q~_GS2 <- C q~_GS2),
  /// its deviation's covariance reset to the initial one (no correlations).
  void relock(const Mat3& C);
  /// The linearisation-point rotations of the last update (R~_GS1, R~_GS2).
  const Mat3& lastR1() const { return R1_; }
  const Mat3& lastR2() const { return R2_; }
  /// 1-sigma of the relative orientation about the S1 axes [rad].
  Vec3 relativeSigma() const;
  /// Normalised innovation squared of the last update (expect ~3).
  double lastNis() const { return last_nis_; }
  std::size_t downweighted() const { return downweighted_; }

 private:
  FilterOptions opt_;
  double dt_;
  double q_var1_, q_var2_;  // T^2 s_w^2 per step [rad^2]
  double b_var_;            // T s_rw^2 per step [(rad/s)^2]
  Quat q1_, q2_;
  Mat3 R1_, R2_;                  // rotation matrices of q1_, q2_ when rotations_valid_
  bool rotations_valid_ = false;  // set by predict, used and cleared by update
  Vec3 b1_, b2_;
  Mat12 P_;
  double last_nis_ = 0.0;
  std::size_t downweighted_ = 0;
};

/// Watches the innovations for a lost lock (the filter confidently wrong, as
/// after a mirrored or slipped heading): over a sliding window the mean
/// normalised innovation squared (NIS, 3 when consistent; at most 11 over a
/// whole recorded dfjimu trial) exceeds `nis_lost`. It then proposes the
/// re-lock the initial alignment would make: the Kabsch rotation that maps
/// the window's u2 = R~_GS2 a_jc,2 onto u1 = R~_GS1 a_jc,1 (when the window
/// spans only one direction, e.g. standing still, the tilt part alone).
struct LockOptions {
  double window_s = 2.0;    ///< sliding window [s]
  double nis_lost = 100.0;  ///< window mean NIS that means "lost"
  double min_angle_deg = 5.0;  ///< smaller corrections are left to the filter [deg]
};

class LockMonitor {
 public:
  LockMonitor(double dt, const LockOptions& options = {});
  /// After each update: its NIS and u1, u2 (G). Returns the rotation C to
  /// apply to sensor 2 when the lock is lost (then the window restarts).
  std::optional<Mat3> push(double nis, const Vec3& u1, const Vec3& u2);
  std::size_t relocks() const { return relocks_; }
  double lastWindowNis() const { return window_nis_; }

 private:
  LockOptions opt_;
  std::size_t window_;
  std::deque<std::pair<Vec3, Vec3>> pairs_;
  std::deque<double> nis_;
  double nis_sum_ = 0.0, window_nis_ = 0.0;
  std::size_t relocks_ = 0;
};

struct FilterRun {
  std::vector<Quat> q_GS1, q_GS2;
  Vec3 bias_correction1 = Vec3::Zero(), bias_correction2 = Vec3::Zero();  ///< at the end
  Mat12 final_covariance = Mat12::Zero();
  std::vector<Vec3> sigma_rel;  ///< relativeSigma() per sample [rad]
  double mean_nis = 0.0;
  std::size_t downweighted = 0;
  std::vector<std::size_t> relock_samples;  ///< where the lock was found lost and re-made
};

/// Runs the filter over all samples. Forward from (q_GS1, q_GS2, P0, b), or
/// backward from the last sample.
FilterRun runFilter(const LinkInputs& in, const FilterOptions& options, const Quat& q_GS1,
                    const Quat& q_GS2, const Mat12& P0, bool backward = false,
                    const Vec3& b1 = Vec3::Zero(), const Vec3& b2 = Vec3::Zero());

/// Initial covariance from the options.
Mat12 initialCovariance(const FilterOptions& options);

}  // namespace jointkin
