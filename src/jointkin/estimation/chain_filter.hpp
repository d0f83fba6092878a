// jointkin: Filt.-algorithm 1 of the paper over N sensors joined by J
// joints (a chain or tree, one sensor per segment): one multiplicative EKF
// whose state holds every sensor's orientation deviation and gyro-bias
// correction, one link measurement per joint. Two sensors and one joint are
// the pair filter of filter.hpp (JointOrientationFilter is this class with
// N = 2: the same code path).
//
// State: q~_GSi (linearisation points), bias corrections b_i [rad/s] (sensor
// frames), and the covariance P of x = [eta_1; ...; eta_N; db_1; ...; db_N]
// in R^6N, LEFT deviations in G: R_GSi = exp([eta_i x]) R~_GSi.
// Time update (paper steps 5-6) per sensor, forward: q_i <- q_i Exp(phi_i -
// T b_i); with deviations in G the step carries eta over unchanged and a
// bias error rotates by -T R~_GSi db in G:
//   F = [ I  Gb ; 0  I ],   Gb = blockdiag(-T R~_GS1, ..., -T R~_GSN)
//   Q = blockdiag(T^2 s_w1^2 I, ..., T^2 s_wN^2 I, T s_rw^2 I, ...)
// (backward passes: q_i <- q_i Exp(-(phi_i - T b_i)) and +T R~).
// Measurement of joint j between parent p and child c (paper eq. 4, 6, 7 in
// left form), u = R~ a_jc:
//   y_j = 0 - (u_p - u_c),   H_j = -[u_p x] at eta_p,  +[u_c x] at eta_c,
//   R_j = s_link,j^2 I_3.
// The joints are processed one after another at one linearisation point
// (sequential updates: the links' noises are independent, so this is the
// stacked update of all joints): joint j's innovation is taken at the state
// the earlier joints moved, y_j = -(e_j(x~) + H_j dx). An innovation whose
// Mahalanobis length d exceeds huber_k is down-weighted (R_j scaled by
// d / huber_k, Huber's weight).
// Relinearisation (steps 12-13), once per sample: q~_i <- exp(eta_i) q~_i,
// b_i <- b_i + db_i, P <- J P J^T with J = I + 1/2 blockdiag([eta_1 x], ...,
// [eta_N x], 0, ..., 0) to first order (P + M P + (M P)^T).
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <vector>

#include "jointkin/math/quaternion.hpp"

namespace jointkin {

/// The filter's settings (both the pair and the chain filter).
struct FilterOptions {
  /// Link noise std [m/s^2]. 0.2: the robust spread of the link residuals
  /// that the smoother finds on recorded body-worn data (0.18-0.20 m/s^2 on
  /// the dfjimu sets); lower values converge faster on clean data.
  double link_sigma = 0.2;
  double gyr_noise1 = 0.0, gyr_noise2 = 0.0;  ///< pair: gyro noise std [rad/s]; 0 = from the trial
  /// Initial std of the root's deviation [rad] (fixes the free global
  /// rotation; the pair's sensor 1).
  double init_sigma1 = 1e-3;
  /// Initial std of every other sensor's deviation [rad] (the relative
  /// orientation is known to the initial alignment's accuracy only).
  double init_sigma2 = 0.3;
  /// The same when the filter starts from a smoother solve's orientations
  /// over the whole trial (offline): that start has seen the data both ways
  /// in time and is within a fraction of a degree on simulated trials. With
  /// 0.3 rad there, the still start's link (gravity alone: the heading
  /// unobservable, the Jacobian's noise giving it a spurious share) turned
  /// the heading by noise-driven updates, 4-9 deg during the still start of
  /// simulated gait (docs/algorithms.md). The smaller of this and
  /// init_sigma2 is used [rad].
  double init_sigma_smoothed = 0.02;
  /// init_sigma2, or for a start from a smoother solve the smaller of it and
  /// init_sigma_smoothed.
  double initSigmaOthers(bool start_from_smoother) const {
    return start_from_smoother ? std::min(init_sigma2, init_sigma_smoothed) : init_sigma2;
  }
  double huber_k = 3.0;  ///< innovation gate, Mahalanobis units; <= 0 = off
  /// The lost-lock monitor's window mean NIS (LockOptions::nis_lost); 0 =
  /// no monitor (`filter --lost-lock-nis`).
  double lost_lock_nis = 100.0;
  /// Estimate the gyro-bias corrections; false = keep the still-start bias.
  bool estimate_bias = true;
  double init_bias_sigma = 0.005;  ///< initial std of db_i [rad/s]
  double bias_random_walk = 1e-4;  ///< [rad/s/sqrt(s)]
  /// The measurement Jacobian's vectors u_p = R~_p a_p, u_c = R~_c a_c
  /// (H = -[u_p x], [u_c x]) low-passed in G, first order, both at the
  /// joint's cut-off from the rates' low-pass of its two sensors
  /// (jacobianLowpass; PreparedTrial::lowpass1/2, `--lowpass`: auto follows
  /// the gyro spectrum and noise); false, or a cut-off 0: the measured ones.
  /// (The two sides at different cut-offs, e.g. 8 Hz and none on gait,
  /// lag one against the other: gait's p90 went 0.15 -> 0.41 deg. Their
  /// mean for both sides linearised a lost lock wrongly: it diverged.)
  /// A measured a_jc carries the accelerometer's noise and the lever term's
  /// (the 5-point angular acceleration times r: 0.2 m/s^2 per axis for
  /// consumer-grade gyros at 100 Hz). In H that noise is taken for signal:
  /// standing still, the rotation about gravity is unobservable, but a noisy
  /// u gives H a small, random component about it, and the filter gains
  /// information it does not have (an errors-in-variables Jacobian; H at the
  /// noise-free vectors would be consistent). On consumer-grade chair rises
  /// (quasi-static, the shank near vertical) the relative heading wandered
  /// 10-17 deg over a minute while the filter's 1-sigma said 0.7-1 deg. The
  /// innovation keeps the measured vectors. docs/algorithms.md.
  bool jacobian_lowpass = true;
  /// The pair's cut-offs [Hz] (set by the start-up from the trial).
  double jacobian_lowpass1_hz = 0.0, jacobian_lowpass2_hz = 0.0;
};

/// One joint of the filter: its sensors and link noise.
struct FilterLink {
  std::size_t parent = 0, child = 1;  ///< sensor indices
  double link_sigma = 0.2;            ///< link noise std [m/s^2]
  /// The Jacobian's vector's low-pass [Hz], 0 = none
  /// (FilterOptions::jacobian_lowpass, jacobianLowpass).
  double jacobian_lowpass_hz = 0.0;
};

/// A joint's Jacobian low-pass from its two sensors' rate cut-offs [Hz]:
/// none when either sensor's rates have content up to the noise floor
/// (cut-off 0: impacts, fast recorded motion), else the higher of the two.
inline double jacobianLowpass(double parent_hz, double child_hz) {
  return parent_hz > 0.0 && child_hz > 0.0 ? std::max(parent_hz, child_hz) : 0.0;
}

/// N sensors (a compile-time N makes the covariance a fixed-size matrix:
/// 2.2 M samples/s for two sensors; Eigen::Dynamic takes any number).
template <int N>
class ChainOrientationFilter {
 public:
  static constexpr int kD = N == Eigen::Dynamic ? Eigen::Dynamic : 6 * N;  // state
  static constexpr int kB = N == Eigen::Dynamic ? Eigen::Dynamic : 3 * N;  // orientations
  using MatP = Eigen::Matrix<double, kD, kD>;
  using VecP = Eigen::Matrix<double, kD, 1>;

  /// `links` in processing order (parents first), `gyr_noise` per sensor
  /// [rad/s], the starting orientations and bias corrections per sensor.
  ChainOrientationFilter(const FilterOptions& options, double dt, std::vector<FilterLink> links,
                         const std::vector<double>& gyr_noise, std::vector<Quat> q0, const MatP& P0,
                         std::vector<Vec3> b0 = {});

  std::size_t sensors() const { return q_.size(); }
  std::size_t joints() const { return links_.size(); }
  /// Time update with every sensor's step rotation phi_i (bias-corrected in
  /// preprocessing; the filter's own correction is applied here) [rad].
  void predict(const Vec3* phi, bool backward = false);
  /// Measurement update: a[2j], a[2j+1] are joint j's joint-centre specific
  /// force seen by its parent and child [m/s^2].
  void update(const Vec3* a);
  /// Re-lock joint j: its child's subtree turned by C in G, their
  /// deviations' covariance reset to the initial one (no correlations), the
  /// bias corrections' too.
  void relock(std::size_t j, const Mat3& C);

  const Quat& q(std::size_t i) const { return q_[i]; }
  const Vec3& biasCorrection(std::size_t i) const { return b_[i]; }
  const MatP& covariance() const { return P_; }
  /// The linearisation point's rotation of sensor i at the last update.
  const Mat3& lastR(std::size_t i) const { return R_[i]; }
  /// 1-sigma of joint j's relative orientation about its parent's axes [rad].
  Vec3 relativeSigma(std::size_t j) const;
  /// Normalised innovation squared of joint j's last update (expect ~3).
  double lastNis(std::size_t j) const { return nis_[j]; }
  std::size_t downweighted() const { return downweighted_; }

 private:
  FilterOptions opt_;
  double dt_;
  std::vector<FilterLink> links_;
  std::vector<std::vector<std::size_t>> subtree_;  // per joint: its child and the sensors below
  std::vector<double> q_var_;                      // T^2 s_w^2 per step, per sensor [rad^2]
  double b_var_;                                   // T s_rw^2 per step [(rad/s)^2]
  std::vector<Quat> q_;
  std::vector<Mat3> R_;           // rotation matrices of q_ when rotations_valid_
  bool rotations_valid_ = false;  // set by predict, used and cleared by update
  std::vector<Vec3> b_;
  MatP P_;
  std::vector<Vec3> u_lp_;         // per link: parent's, child's low-passed u (G)
  bool u_lp_valid_ = false;        // u_lp_ holds a previous update's
  std::vector<double> lp_T_, lp_w_;  // per link: the low-pass weight for an interval
  std::size_t steps_since_update_ = 0;
  std::vector<double> nis_;
  std::size_t downweighted_ = 0;
};

/// The initial covariance: the root's deviation init_sigma1, the other
/// sensors' init_sigma2, the bias corrections init_bias_sigma (when estimated).
Eigen::MatrixXd initialChainCovariance(const FilterOptions& options, std::size_t sensors,
                                       std::size_t root = 0);

extern template class ChainOrientationFilter<2>;
extern template class ChainOrientationFilter<3>;
extern template class ChainOrientationFilter<4>;
extern template class ChainOrientationFilter<5>;
extern template class ChainOrientationFilter<Eigen::Dynamic>;

}  // namespace jointkin
