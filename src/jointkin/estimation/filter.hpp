// jointkin: Filt.-algorithm 1 of the paper for two sensors: the chain
// filter of chain_filter.hpp (its equations) with N = 2, one joint, sensor 1
// the parent (the root) and sensor 2 the child. The state is
// x = [eta_1; eta_2; db_1; db_2] in R^12: LEFT orientation deviations in G
// (R_GSi = exp([eta_i x]) R~_GSi) and gyro-bias corrections, the latter
// because the bias removed in preprocessing is only as good as the still
// start, and it drifts. (With body-frame deviations, R = R~ (I + [eta x]) as
// the paper writes, F is the transposed step rotation, not I.)
#pragma once
#include <string>
#include <cstdint>
#include <array>

#include <Eigen/Core>
#include <deque>
#include <optional>
#include <vector>

#include "jointkin/estimation/chain_filter.hpp"
#include "jointkin/estimation/link_model.hpp"

namespace jointkin {

using Mat6 = Eigen::Matrix<double, 6, 6>;
using Mat12 = Eigen::Matrix<double, 12, 12>;

/// The filter itself, one sample at a time (offline and online share it).
class JointOrientationFilter {
 public:
  JointOrientationFilter(const FilterOptions& options, double dt, const Quat& q_GS1,
                         const Quat& q_GS2, const Mat12& P0, const Vec3& b1 = Vec3::Zero(),
                         const Vec3& b2 = Vec3::Zero());

  /// Time update with the step rotations phi_i of the sample interval [rad]
  /// (bias-corrected in preprocessing; the filter's own correction is applied
  /// here). Forward: q <- q Exp(phi - T b); backward: q <- q Exp(-(phi - T b)).
  void predict(const Vec3& phi1, const Vec3& phi2, bool backward = false) {
    const Vec3 phi[2] = {phi1, phi2};
    f_.predict(phi, backward);
  }
  /// Measurement update with the joint-centre accelerations of this sample.
  void update(const Vec3& a1, const Vec3& a2) {
    const Vec3 a[2] = {a1, a2};
    f_.update(a);
  }

  const Quat& q_GS1() const { return f_.q(0); }
  const Quat& q_GS2() const { return f_.q(1); }
  const Vec3& biasCorrection1() const { return f_.biasCorrection(0); }
  const Vec3& biasCorrection2() const { return f_.biasCorrection(1); }
  const Mat12& covariance() const { return f_.covariance(); }
  /// Re-lock: sensor 2's orientation turned by C in G (q~_GS2 <- C q~_GS2),
  /// its deviation's covariance reset to the initial one (no correlations).
  void relock(const Mat3& C) { f_.relock(0, C); }
  /// The linearisation-point rotations of the last update (R~_GS1, R~_GS2).
  const Mat3& lastR1() const { return f_.lastR(0); }
  const Mat3& lastR2() const { return f_.lastR(1); }
  /// 1-sigma of the relative orientation about the S1 axes [rad].
  Vec3 relativeSigma() const { return f_.relativeSigma(0); }
  /// Normalised innovation squared of the last update (expect ~3).
  double lastNis() const { return f_.lastNis(0); }
  std::size_t downweighted() const { return f_.downweighted(); }

 private:
  ChainOrientationFilter<2> f_;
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
  double nis_lost = 100.0;  ///< window mean NIS that means "lost"; <= 0: never
  double min_angle_deg = 5.0;  ///< smaller corrections are left to the filter [deg]
};

/// The monitor's options for a filter's (FilterOptions::lost_lock_nis).
inline LockOptions lockOptions(const FilterOptions& f) {
  LockOptions o;
  o.nis_lost = f.lost_lock_nis;
  return o;
}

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

/// The median of the link updates' normalised innovation squared (NIS),
/// from a histogram of 24 bins per decade over 1e-6 ... 1e9 (bounded memory
/// for streams; within 5 % of the exact median).
class NisMedian {
 public:
  void add(double nis);
  /// 0 before any update.
  double median() const;

 private:
  static constexpr int kPerDecade = 24, kLowDecade = -6, kDecades = 15;
  std::array<std::uint64_t, kPerDecade * kDecades> bins_{};
  std::uint64_t n_ = 0;
};

/// The link contradicts the data over the whole trial, not in spans: the
/// median NIS of the (start) filter's link updates above this (about 3
/// where the link sigma fits; 0.13-2.74 on 159 simulated runs and joints of
/// eight families and four limbs, good and consumer grade, online, offline
/// and per chain joint; 0.15-1.40 on the 15 recorded dfjimu sets; a gyro
/// read in the wrong unit 105 and more, offline; docs/algorithms.md).
inline constexpr double kMaxMedianNis = 100.0;

/// A filter that keeps re-locking: its re-locks reset the innovations, so
/// its median understates the misfit (a chain streamed with its rad/s gyros
/// read as deg/s re-locked every 2 s at medians 16.9-86.6 per joint, exit 0
/// under kMaxMedianNis). Refused where the median exceeds this and the lock
/// was lost at least once per kMaxRelockInterval seconds (and 3 times):
/// none of the valid runs above re-locked at all, and a gait whose
/// accelerometers lag 12 ms, streamed without the lag's compensation (3.6
/// deg RMS, 0.28 without the lag: warned, not refused), reaches 16.9
/// without a re-lock.
inline constexpr double kMaxMedianNisRelocking = 15.0;
inline constexpr double kMaxRelockInterval = 10.0;  // [s]

/// Throws EstimationError (Setting::GyrUnit) when median_nis exceeds
/// kMaxMedianNis, or kMaxMedianNisRelocking where the filter re-locked
/// `relocks` times in `span_s` seconds as often as that allows, naming the
/// likely causes (first a given r or biases, when `given`); `who` starts the
/// message ("the smoother's start filter"). Else, where the median exceeds
/// kMaxMedianNisRelocking (a lock kept, the link fitting worse than it
/// should everywhere: that 12-ms lag streamed came out 3.6 deg RMS against
/// 0.28 without it), returns a warning; else "".
std::string checkLinkConsistency(double median_nis, const std::string& who, bool given = false,
                                 std::size_t relocks = 0, double span_s = 0.0);

struct FilterRun {
  std::vector<Quat> q_GS1, q_GS2;
  Vec3 bias_correction1 = Vec3::Zero(), bias_correction2 = Vec3::Zero();  ///< at the end
  Mat12 final_covariance = Mat12::Zero();
  std::vector<Vec3> sigma_rel;  ///< relativeSigma() per sample [rad]
  double mean_nis = 0.0;
  double median_nis = 0.0;  ///< forward runs (NisMedian); 0 backward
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
