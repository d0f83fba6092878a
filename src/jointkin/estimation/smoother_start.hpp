// jointkin: what the smoother starts from, shared by `smooth` and by the
// filter's calibration: the forward filter from the initial alignment, then a
// backward pass from its converged end state, so that every sample starts
// from an estimate that has seen enough motion; and the calibration (r and
// the accelerometer biases) from the smoother alone, at its calibration rate.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "jointkin/error.hpp"
#include "jointkin/estimation/filter.hpp"
#include "jointkin/estimation/heading_observability.hpp"
#include "jointkin/estimation/initial_alignment.hpp"
#include "jointkin/estimation/smoother.hpp"
#include "jointkin/model/preprocess.hpp"

namespace jointkin {

/// Throws EstimationError "<what> diverged (NaN)" when an orientation is not finite.
void checkFiniteOrientations(const std::vector<Quat>& q, const char* what);

struct SmootherSeed {
  InitialAlignment alignment;
  std::vector<Quat> q_GS1, q_GS2;  ///< the backward pass's orientations, per sample
  double forward_mean_nis = 0.0;
  double forward_median_nis = 0.0;  ///< checkLinkConsistency's (filter.hpp)
  std::size_t forward_downweighted = 0;
};

/// The forward filter over `in` from the initial alignment (the still start
/// `still`, align_window_s of motion), then the backward pass from its end
/// state: the end's bias covariance kept, the orientations reset to the
/// gauge prior on sensor 1 and a small one on sensor 2. `fo`'s gyro noise
/// (when 0) from `prep`, its link sigma fo's and the gyro noise that the
/// angular acceleration carries through the lever term (smoother_start.cpp).
/// Throws EstimationError when a pass diverges.
SmootherSeed seedSmoother(const ImuTrial& trial, const LinkInputs& in,
                          const std::optional<StillStats>& still, const PreparedTrial& prep,
                          FilterOptions fo, double align_window_s);

/// A smoother that did not converge is solved again from a start filter
/// whose link sigma is this many times larger (0.2 -> 0.5 m/s^2), up to
/// kRetrySolves times (then 1.25 m/s^2).
inline constexpr double kRetryLinkSigmaFactor = 2.5;
inline constexpr int kRetrySolves = 2;

/// Widens fo's link sigma by kRetryLinkSigmaFactor for a solve run once
/// more; returns the clause that says so ("solved again from a start that
/// trusts the link less (0.5 m/s^2)").
std::string trustTheLinkLess(FilterOptions& fo);

/// After a solve of `what` ("the smoother") failed with e, the `retry`-th
/// time (0: the first solve): whether to solve again from a start that
/// trusts the link less. Yes when it did not converge (MaxIterations)
/// within kRetrySolves retries; then fo is widened (trustTheLinkLess) and
/// `note` says so ("the smoother did not converge from the filter's start
/// (...); solved again ..."). No when the two sensors' samples drift apart
/// in time (clockDriftHint): from a less trusting start such a trial
/// converges to a wrong answer (400 ppm over 200 s: 4.7 deg RMS), so that
/// failure stays a failure and the caller says why.
bool retryTrustingTheLinkLess(const ImuTrial& trial, const EstimationError& e, int retry,
                              FilterOptions& fo, const std::string& what, std::string& note);

/// The smoother's calibration of one joint, without the full-rate pass.
struct SmootherCalibration {
  LinkCalibration calibration;
  Eigen::MatrixXd covariance;  ///< 12x12 (r1, r2, b1, b2), or 0x0
  std::vector<WeakBiasAnalysis> weak_bias;
  /// The solve's orientations at sample 0: a start that has seen the whole
  /// buffer, both ways in time.
  Quat q_GS1_0 = Quat::Identity(), q_GS2_0 = Quat::Identity();
  int iterations = 0;
  double rate_hz = 0.0;  ///< solved at
  bool converged = false;
  /// The relative heading's profile at this solve's orientations
  /// (heading_observability.hpp).
  std::optional<HeadingObservability> heading;
  /// Each accelerometer's lag behind its gyro at this solve's orientations.
  std::optional<AccelerometerLag> acc_lag;
  /// The median NIS of the solve's start filter (checkLinkConsistency).
  double seed_median_nis = 0.0;
  /// Set when the first solve did not converge and this one started from a
  /// filter trusting the link less (kRetryLinkSigmaFactor): what happened.
  std::string retried;
};

/// The lag's regressor (SensorSteps::y_rate, accelerometerRateInBand) of a
/// two-sensor chain from its trial, each sensor in its band (lagRegressorCutoff).
void setAccelerometerRates(ChainInputs& chain, const ImuTrial& trial, const PreparedTrial& prep);

/// r and the accelerometer biases estimated with the orientations by the
/// smoother (`so`: its calibration mode, rate and priors) from the start
/// `start` (r, biases; typically the joint-centre fit's), near-hinge motion's
/// unobservable direction of r held when `hinge_direction` is given. The
/// orientations of that solve are not kept: the full-rate pass is skipped.
/// With `profile` (the trial's HeadingSamples), the heading's profile and
/// the accelerometers' lags at its orientations are kept too. A solve that
/// does not converge is run once more from a start filter trusting the link
/// less, as the smoother's (pipeline.cpp estimateOnceOrRetry; not when the
/// sensors' clocks drift apart, clockDriftHint): `retried` says so.
SmootherCalibration calibrateBySmoother(const ImuTrial& trial, const PreparedTrial& prep,
                                        const std::optional<StillStats>& still,
                                        const LinkCalibration& start,
                                        const std::optional<Vec6>& hinge_direction,
                                        const FilterOptions& fo, SmootherOptions so,
                                        double align_window_s,
                                        const HeadingSamples* profile = nullptr);

}  // namespace jointkin
