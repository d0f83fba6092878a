// jointkin: trial -> joint angles, the steps `smooth` and `filter` share:
// preprocess (bias, noise, angular acceleration), joint centre (unless
// given), initial alignment, the forward filter, and for the smoother a
// backward filter pass as its starting point and the Ceres solve.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "jointkin/estimation/filter.hpp"
#include "jointkin/estimation/heading_excitation.hpp"
#include "jointkin/estimation/heading_observability.hpp"
#include "jointkin/estimation/initial_alignment.hpp"
#include "jointkin/estimation/joint_center.hpp"
#include "jointkin/estimation/smoother.hpp"
#include "jointkin/estimation/smoother_start.hpp"
#include "jointkin/estimation/stream_filter.hpp"
#include "jointkin/io/json_file.hpp"
#include "jointkin/model/sampling.hpp"
#include "jointkin/model/trial_check.hpp"
#include "jointkin/profile.hpp"

namespace jointkin {

/// Rounds of the accelerometer lag's compensation (PipelineOptions).
inline constexpr int kLagRounds = 5;

struct PipelineOptions {
  std::string method = "smooth";  ///< smooth | filter
  std::optional<Vec3> r1, r2;     ///< given joint-centre vectors [m]; else estimated
  /// Given accelerometer biases [m/s^2], held fixed; else estimated.
  std::optional<Vec3> acc_bias1, acc_bias2;
  JointCenterOptions joint_center;
  DerivativeOptions derivative;  ///< the angular acceleration's low-pass
  FilterOptions filter;
  /// The offline filter's calibration solve starts from this filter instead
  /// of `filter` (StreamFilterOptions::calibration_start_filter).
  std::optional<FilterOptions> calibration_start_filter;
  /// The filter's start-up (calibration buffer, still start); r1, r2 and the
  /// joint-centre and filter options are taken from the fields above.
  StreamFilterOptions stream = offlineStream();

  /// Offline the filter calibrates r on the whole trial.
  static StreamFilterOptions offlineStream() {
    StreamFilterOptions s;
    s.calib_s = 0.0;
    return s;
  }
  SmootherOptions smoother;
  double align_window_s = 30.0;  ///< motion used for the initial relative heading [s]
  /// The least heading excitation (heading_excitation.hpp) either sensor
  /// must show before the angles are estimated; 0 (the default): no
  /// screen, the estimate's own heading sigma decides.
  double min_heading_excitation = kMinHeadingExcitation;
  /// Each accelerometer's lag behind its gyro [s]: given (then applied), or
  /// estimated after the smoother's solve and, where the link says so
  /// (heading_observability.hpp AccelerometerLag: z >= 3, a tenth of a
  /// sample or more; then down to a hundredth), compensated and solved again
  /// (at most kLagRounds times; estimateRoundsOf, docs/algorithms.md step 2).
  std::optional<std::pair<double, double>> acc_lag_s;
  bool estimate_acc_lag = true;
  /// The lags as unknowns of the smoother's calibration solve
  /// (SmootherOptions::estimate_acc_lag), for the first round's second
  /// estimate (estimateRoundsOf); not for a trial's answer itself.
  bool joint_acc_lag = false;
  /// Give a resampled accelerometer's kernel to its sensor's angular
  /// acceleration (model/sampling.hpp). Off by default: it helps gait and
  /// jogging from 25 / 50 Hz and hurts cycling (docs/algorithms.md). The
  /// resampled channels are detected and reported either way.
  bool equalize_bands = false;
  /// Interpolate resampled channels again from their native samples
  /// (model/sampling.hpp reinterpolate()) before estimating.
  bool reinterpolate = true;
  /// Refuse a joint whose relative heading's 1-sigma from the estimate
  /// (heading_observability.hpp) exceeds this [deg]; 0: no check.
  double max_heading_sigma_deg = kMaxHeadingSigmaDeg;

  /// The filter's stream options: `stream` with r, the biases, the
  /// joint-centre, derivative and filter options and the alignment window
  /// taken from the fields above (one place for offline and online runs).
  StreamFilterOptions streamOptions() const;
  /// The same for a stream that has no "whole trial": a calibration buffer
  /// of stream.calib_s, or 20 s when that is 0 (`filter --online`).
  StreamFilterOptions onlineStreamOptions() const;
};

struct StageTimes {
  double read = 0, preprocess = 0, joint_center = 0, initialise = 0, solve = 0, write = 0;
};

/// A given r shorter than this [m] is refused: the sensor would sit at the
/// joint centre.
inline constexpr double kMinGivenR = 0.005;

struct PipelineResult {
  std::string method;
  /// How well the motion determines the relative heading (not computed by
  /// a filter with a calibration window).
  std::optional<HeadingExcitation> heading;
  /// Channels found resampled from a native rate (model/sampling.hpp); the
  /// estimators then worked on the trial with each sensor's bands equalized.
  TrialSampling sampling;
  /// How well the estimate's relative heading is determined (offline runs).
  std::optional<HeadingObservability> heading_sigma;
  /// Each accelerometer's lag behind its gyro, from the estimate (smoother):
  /// what the last solve found, and what the trial was compensated by.
  std::optional<AccelerometerLag> acc_lag;
  std::optional<std::pair<double, double>> acc_lag_applied;
  std::vector<Quat> q_GS1, q_GS2;  ///< estimated sensor orientations in G
  std::vector<Vec3> sigma_rel;     ///< filter: 1-sigma of q_S1S2 about S1 axes [rad]
  Vec3 r1 = Vec3::Zero(), r2 = Vec3::Zero();
  /// The final calibration (r and accelerometer biases) the angles rest on,
  /// and where it comes from: "smoother" (estimated with the orientations),
  /// "filter refinement", "joint-centre fit" or "given".
  LinkCalibration calibration;
  std::string calibration_source;
  /// Its 12x12 covariance (r1, r2, b1, b2) when known, else 0x0.
  Eigen::MatrixXd calibration_covariance;
  std::optional<JointCenterResult> joint_center;  ///< when estimated
  PreparedTrial prep;                             ///< without the big arrays
  /// The initial relative heading's alignment; empty when the filter
  /// started from its smoother solve's orientations instead.
  std::optional<InitialAlignment> alignment;
  std::size_t buffered = 0;  ///< filter: rows held back for the start-up
  double filter_mean_nis = 0.0;
  double filter_median_nis = 0.0;  ///< checkLinkConsistency's (filter.hpp)
  double filter_link_sigma = 0.0;  ///< used by the filter [m/s^2]
  double filter_init_sigma2 = 0.0;  ///< the filter's initial sigma of sensor 2 [rad]
  std::vector<double> filter_relock_times;  ///< [s], when the filter re-locked
  std::size_t filter_downweighted = 0;
  std::optional<SmootherResult> smoother;
  /// The filter: the smoother's refinement of its calibration, when made.
  std::optional<SmootherCalibration> filter_calibration;
  StageTimes times;
  /// Where the run's time and memory went, stage by stage (profile.hpp).
  StageProfile profile;
  /// Doubts about this result (logged as they arise, and in the report's
  /// warnings): a given cut-off below the motion's band, repaired spikes, ...
  std::vector<std::string> warnings;

  /// q_S1S2[t] = q_GS1[t]* q_GS2[t] (paper eq. 10).
  std::vector<Quat> relative() const;
};

/// The smoother's starting point for a pair of sensors: the inputs at the
/// joint-centre fit's calibration and the backward filter pass's
/// orientations. Fills res's joint_center, alignment, filter statistics and
/// the times up to "initialise". The chain estimator starts each joint so.
struct SmootherStart {
  PreparedTrial prep;
  LinkInputs in;
  std::vector<Quat> q_GS1, q_GS2;
};
SmootherStart startSmoother(const ImuTrial& trial, const TrialCheck& check,
                            const PipelineOptions& options, PipelineResult& res);

/// Runs the whole estimation. Throws EstimationError when it fails.
PipelineResult estimateJointAngles(const ImuTrial& trial, const TrialCheck& check,
                                   const PipelineOptions& options);

/// The smoother's summary for reports ("solver"): iterations, costs,
/// termination, sigmas (two sensors: link_sigma_m_s2, gyr_sigma1/2_rad_s;
/// a chain: per joint and per sensor lists), loss, rates, times.
Json smootherJson(const SmootherResult& s, const SmootherOptions& options, double trial_rate_hz);
/// The stage times for reports ("time_s", with their total).
Json stageTimesJson(const StageTimes& times);
/// The stages of a profile for reports ("profile": stage, seconds, calls,
/// peak_rss_mb, in the order they first ended).
Json profileJson(const StageProfile& profile);
/// The report's "heading_excitation": both sensors' (under the keys given)
/// and the least needed.
Json headingExcitationJson(const HeadingExcitation& h, double min_needed,
                           const char* key1 = "sensor1", const char* key2 = "sensor2");

/// The report's "heading_observability": the heading's 1-sigma, offset
/// and profile ratio (null: unbounded), and the largest allowed.
Json headingObservabilityJson(const HeadingObservability& h, double max_sigma_deg);

/// What a finished stream filter found (its calibration, start-up and
/// filter statistics), as a PipelineResult without orientations: for the
/// report of `filter --online` (runStreamFilter adds the orientations).
PipelineResult streamFilterResult(const StreamFilter& sf, const PipelineOptions& opt,
                                  const std::string& source);

/// The report JSON of docs/conventions.md (without reference metrics).
Json pipelineReport(const ImuTrial& trial, const TrialCheck& check,
                           const PipelineOptions& options, const PipelineResult& result);

}  // namespace jointkin
