// jointkin: the filter as a causal stream (`jointkin filter`, with or without
// --online): one row in, angle rows out, at most two samples behind the input
// (the 5-point angular acceleration needs two samples ahead; above
// max_update_hz, 2 m samples).
//
// Start-up: rows are buffered until the start is calibrated, then the buffer
// is processed (catch-up) and the rest streams:
//   - the still start gives the gyro bias and noise (the first --static-seconds,
//     or detected);
//   - online the first calib_s seconds are buffered; without r1, r2 they
//     give r1, r2, the accelerometer biases (joint-centre fit) and the
//     initial relative heading (alignment); with r1, r2 given the biases are
//     taken as given (default 0) and the start is the smoother's solve over
//     the buffer with the calibration held;
//   - what is estimated of r and the biases is then refined by the smoother's
//     calibration solve on the buffered rows (calibrateBySmoother, unless
//     smoother.calibrate is off): offline on the whole trial; online on the
//     first calib_s seconds only when asked (refine_in_window);
//   - offline the filter starts from the orientations of that solve at
//     sample 0 (a start that has seen the whole trial both ways in time),
//     with r and the biases held when nothing is left to estimate.
// Offline and online runs are the same code after the start: a stream
// started from the same orientations and calibration gives the same angles.
#pragma once

#include <algorithm>
#include <deque>
#include <optional>
#include <string>
#include <vector>

#include "jointkin/estimation/heading_excitation.hpp"
#include "jointkin/estimation/heading_observability.hpp"
#include "jointkin/estimation/filter.hpp"
#include "jointkin/estimation/joint_center.hpp"
#include "jointkin/estimation/smoother_start.hpp"
#include "jointkin/io/trial_csv.hpp"
#include "jointkin/model/preprocess.hpp"

namespace jointkin {

struct StreamFilterOptions {
  std::optional<Vec3> r1, r2;                               ///< given joint-centre vectors [m]
  Vec3 acc_bias1 = Vec3::Zero(), acc_bias2 = Vec3::Zero();  ///< given biases [m/s^2]
  /// acc_bias1/2 were given (held). Otherwise, with r given, the biases are
  /// fitted (joint-centre fit with r held) when the calibration buffer is
  /// the whole input (offline), else taken as acc_bias1/2 (default 0).
  bool acc_bias_given = false;
  /// Calibration buffer without r [s]; <= 0: the whole input (offline).
  double calib_s = 20.0;
  double align_window_s = 30.0;  ///< motion used for the initial heading, at most [s]
  /// PipelineOptions::min_heading_excitation; checked offline only (a
  /// calibration window does not show the whole trial's motion).
  double min_heading_excitation = kMinHeadingExcitation;
  double static_s = 0.0;         ///< still start [s]; 0 = detect
  double time_tolerance = 0.25;  ///< allowed step deviation, fraction of the nominal step
  /// Faster inputs get the link update at every m-th sample only (the
  /// smallest m that brings the update rate to this or below), with the
  /// angular acceleration from samples m apart; the gyro steps run at every
  /// sample, the output has every row. At 10 kHz the 5-point difference of
  /// adjacent samples amplifies gyro noise 100-fold (measured: filter 7.5 deg
  /// on a 10 kHz gait). The output then lags 2 m samples. 0 = never [Hz].
  double max_update_hz = 200.0;
  JointCenterOptions joint_center;
  DerivativeOptions derivative;  ///< for the calibration's joint-centre fit
  FilterOptions filter;
  /// The filter that starts the calibration's solve (smoother_start.hpp
  /// seedSmoother): `filter` unless set (a retry that trusts the link less).
  std::optional<FilterOptions> calibration_start_filter;
  /// The calibration's refinement: r and the biases that are not given are
  /// estimated with the orientations by the smoother (its calibration solve
  /// alone, at smoother.calibration_rate_hz) from the joint-centre fit's,
  /// over the buffered rows; smoother.calibrate = false keeps the fit's
  /// (fix_r, fix_bias: hold those). The joint-centre fit's norm-based link
  /// trades r and the biases against each other where the motion leaves
  /// them weakly determined; the filter cannot refine them itself.
  SmootherOptions smoother;
  /// With a calibration buffer (calib_s > 0, `filter --online`) the
  /// refinement runs only when this is set: over 20 s of gait or cycling it
  /// made good-grade sensors worse (10 seeds, p90: gait 0.27 -> 0.32,
  /// cycling 0.56 -> 1.25 deg) while helping consumer-grade ones
  /// (docs/algorithms.md). The CLI sets it when --calibrate is given.
  bool refine_in_window = false;

  /// Offline (no calibration buffer): the start-up waits for and sees the
  /// whole input, also when r and the biases are all given (the start's
  /// orientations then come from the smoother's solve with them held).
  /// Otherwise (`filter --online`) it starts on the first rows.
  bool startsOnWholeInput() const { return calib_s <= 0.0; }
};

struct AngleRow {
  double t = 0.0;
  Quat q_GS1, q_GS2;
  Quat q_S1S2;
  Vec3 sigma_rad = Vec3::Zero();  ///< 1-sigma about the S1 axes
};

/// What the start-up found, for reports and logs.
struct StreamCalibration {
  bool done = false;
  double rate_hz = 0.0;
  std::optional<StillStats> still;
  Vec3 r1 = Vec3::Zero(), r2 = Vec3::Zero();
  Vec3 acc_bias1 = Vec3::Zero(), acc_bias2 = Vec3::Zero();
  std::optional<JointCenterResult> joint_center;  ///< when r was estimated
  std::optional<HeadingExcitation> heading;       ///< offline only
  /// Offline only: the samples the heading's sigma is profiled on once the
  /// pass has the orientations (heading_observability.hpp).
  std::optional<HeadingSamples> heading_samples;
  /// Offline: the profile at the smoother solve's orientations that
  /// calibrated or started the filter (the filter's own orientations follow
  /// each sample's link and align its noise: an ergometer's hip looked
  /// loosely determined, profile_min_z 2.3, where the smoother's is flat).
  std::optional<HeadingObservability> heading_sigma;
  /// Offline: the accelerometers' lags at that solve's orientations.
  std::optional<AccelerometerLag> acc_lag;
  /// The smoother's refinement of r and the biases, when made.
  std::optional<SmootherCalibration> smoother;
  PreparedTrial prep;                             ///< scalars only
  std::size_t buffered = 0;                       ///< rows held back at the start
  double link_sigma = 0.0;  ///< the filter's link std with the lever-noise term [m/s^2]
  double init_sigma2 = 0.0;  ///< the filter's initial sigma of sensor 2 (FilterOptions::initSigmaOthers) [rad]
  std::vector<std::string> warnings;
  /// The initial alignment that started the filter; empty when the
  /// smoother's solve gave the start.
  std::optional<InitialAlignment> alignment;
};

/// What the filter starts from: StreamFilter's start-up on the rows it
/// buffered (or the whole trial offline), and the chain filter's per joint.
struct FilterStart {
  StreamCalibration cal;  ///< r, biases, still start, noise (prep: scalars only)
  Quat q_GS1 = Quat::Identity(), q_GS2 = Quat::Identity();  ///< initial alignment
  /// The filter's options with the trial's gyro noise and the link std
  /// with the lever-noise term (cal.link_sigma).
  FilterOptions filter;
  std::size_t stride = 1;  ///< link updates at every stride-th sample (max_update_hz)
};

/// The start-up of a trial's first rows `tr` at the step dt [s]: still
/// start, joint-centre fit (or the given r and biases), initial alignment.
FilterStart startFilter(const ImuTrial& tr, const StreamFilterOptions& options, double dt);

/// The stream's angular acceleration at sample k from the bias-corrected
/// rates w(j) of samples h apart (T = h dt), samples up to `last` known:
/// angularAcceleration() (preprocess.hpp) at that spacing, the 5-point
/// difference where two neighbours on each side are known, 3-point or
/// one-sided near the ends. w(j) is called for j in [k - 2h, k + 2h].
template <typename Rates>
Vec3 streamAngularAcceleration(const Rates& w, std::size_t k, std::size_t last, std::size_t h,
                               double T) {
  if (k >= 2 * h && k + 2 * h <= last) {
    return (w(k - 2 * h) - 8.0 * w(k - h) + 8.0 * w(k + h) - w(k + 2 * h)) / (12.0 * T);
  }
  if (last == 0) return Vec3::Zero();
  if (k < h) return (w(std::min(last, k + h)) - w(k)) / T;
  if (k + h > last) return (w(k) - w(k - h)) / T;
  return (w(k + h) - w(k - h)) / (2.0 * T);  // near an end
}

class StreamFilter {
 public:
  StreamFilter(const StreamFilterOptions& options, std::string source);

  /// Adds one row (times strictly increasing, uniform); appends the rows
  /// that are ready to `out`. Throws InputError (timing) naming the line.
  void push(const TrialRow& row, std::vector<AngleRow>& out);
  /// End of the input: appends the remaining rows. Throws EstimationError
  /// when the input was too short to calibrate, or (online, calib_s > 0)
  /// ended before the calibration window was full. After it, push() and
  /// finish() throw std::logic_error (the stream is closed).
  void finish(std::vector<AngleRow>& out);

  /// Expected number of rows (offline): reserves the start-up buffer.
  void reserve(std::size_t rows) { buffer_.reserve(rows); }

  const StreamCalibration& calibration() const { return cal_; }
  std::size_t downweighted() const { return filter_ ? filter_->downweighted() : 0; }
  /// Mean normalised innovation squared so far (expect ~3 when consistent).
  double meanNis() const {
    return n_updates_ ? nis_sum_ / static_cast<double>(n_updates_) : 0.0;
  }
  /// Median NIS of the link updates so far (NisMedian).
  double medianNis() const { return nis_median_.median(); }
  /// The link update rate [Hz] (the input's up to max_update_hz).
  double updateRateHz() const { return cal_.rate_hz / static_cast<double>(stride_); }
  /// Times [s] at which the lock was found lost and re-made (LockMonitor).
  const std::vector<double>& relockTimes() const { return relock_times_; }

 private:
  bool calibrationReady() const;
  void calibrate(std::vector<AngleRow>& out);
  void checkTiming(const TrialRow& row);
  /// Feeds sample k of the window into the filter once w[k+2] is known (or at the end).
  void emit(std::size_t k, std::vector<AngleRow>& out, bool at_end);

  StreamFilterOptions opt_;
  std::string source_;
  StreamCalibration cal_;
  std::vector<TrialRow> buffer_;  // start-up rows
  double dt_ = 0.0;
  double t_prev_ = 0.0;
  long line_prev_ = 0;
  std::size_t n_in_ = 0, n_out_ = 0, n_updates_ = 0;
  std::size_t stride_ = 1;  // link updates at every stride_-th sample
  double nis_sum_ = 0.0;
  NisMedian nis_median_;
  bool finished_ = false;  // finish() was called: push() and finish() throw
  // The last rows (bias-corrected rates), for the 5-point difference.
  std::deque<TrialRow> recent_;
  std::size_t recent_first_ = 0;  // sample index of recent_.front()
  Vec3 w_prev1_, w_prev2_;        // rates of the last filtered sample
  std::optional<JointOrientationFilter> filter_;
  std::optional<LockMonitor> lock_;
  std::vector<double> relock_times_;
  Quat q1_0_, q2_0_;
};

}  // namespace jointkin
