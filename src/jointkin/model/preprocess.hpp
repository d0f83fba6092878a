// jointkin: preprocessing shared by every estimator: still periods, gyro bias
// and noise from the initial still period, angular acceleration.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "jointkin/math/quaternion.hpp"
#include "jointkin/model/imu_trial.hpp"
#include "jointkin/model/sampling.hpp"

namespace jointkin {

/// Thresholds for "both sensors are still".
struct StillOptions {
  double window_s = 0.25;            ///< moving window length [s]
  double gyr_std_max = 0.035;        ///< max per-axis gyro std in the window [rad/s]
  double gyr_mean_max = 0.15;        ///< max |mean gyro| in the window [rad/s] (bias included)
  double acc_std_max = 0.25;         ///< max per-axis accelerometer std in the window [m/s^2]
  double min_duration_s = 0.5;       ///< shorter still stretches are not reported [s]
  double initial_start_max_s = 0.5;  ///< the initial still period must begin by then [s]
};

/// A still stretch: samples [begin, end).
struct StillPeriod {
  std::size_t begin = 0, end = 0;
  double t_begin = 0.0, t_end = 0.0;
  double duration() const { return t_end - t_begin; }
};

/// Statistics of one sensor over a still period.
struct SensorStillStats {
  Vec3 gyr_bias = Vec3::Zero();       ///< mean gyro [rad/s], in the sensor frame
  Vec3 gyr_noise_std = Vec3::Zero();  ///< per-axis gyro std [rad/s]
  /// Per axis: the standard error of gyr_bias, the larger of the white-noise
  /// value std / sqrt(n) and the batch-means one (the spread of the means of
  /// 5 consecutive blocks / sqrt(5)), which also counts slow motion (sway)
  /// that the mean takes for bias [rad/s].
  Vec3 gyr_bias_se = Vec3::Zero();
  Vec3 acc_mean = Vec3::Zero();       ///< mean specific force [m/s^2]
  Vec3 acc_noise_std = Vec3::Zero();  ///< per-axis accelerometer std [m/s^2]
  double acc_magnitude = 0.0;         ///< |acc_mean| [m/s^2]
};

/// Both sensors over the initial still period.
struct StillStats {
  /// The still period. When it was detected, the statistics leave out its
  /// last window, which reaches into the first movement.
  StillPeriod period;
  SensorStillStats s1, s2;
};

/// All still stretches where both sensors are still, in time order.
std::vector<StillPeriod> findStillPeriods(const ImuTrial& trial, const StillOptions& opt = {});

/// Statistics of both sensors over samples [begin, end).
StillStats stillStats(const ImuTrial& trial, std::size_t begin, std::size_t end);

/// The initial still period: the first `static_seconds` of the trial when
/// given (> 0), else the first detected still period when it begins within
/// opt.initial_start_max_s of the start. nullopt when there is none.
std::optional<StillStats> initialStill(const ImuTrial& trial, double static_seconds = 0.0,
                                       const StillOptions& opt = {});
/// The same from still periods already found by findStillPeriods(trial, opt).
std::optional<StillStats> initialStill(const ImuTrial& trial,
                                       const std::vector<StillPeriod>& periods,
                                       double static_seconds, const StillOptions& opt);

/// Angular acceleration by the 5-point central difference
///   dw[k] = (w[k-2] - 8 w[k-1] + 8 w[k+1] - w[k+2]) / (12 dt),
/// 3-point central one sample from the ends and one-sided at the ends.
Eigen::Matrix3Xd angularAcceleration(const Eigen::Matrix3Xd& gyr, double dt);

/// The accelerometer's rate d y / dt [m/s^3] below cutoff_hz (a windowed-sinc
/// low-pass, then the 5-point difference): the regressor of
/// an accelerometer's lag behind its gyro (LaggedLinkCost). Unfiltered, the
/// accelerometer's white noise drew the lag found towards a third of the
/// truth (simulate cycling --vary --seed 1 --acc-lag 12.25,0.31, a residual
/// lag of 3.25 ms found as 1.03; 3.27 with the noise at 0.001 m/s^2).
Eigen::Matrix3Xd accelerometerRateInBand(const Eigen::Matrix3Xd& acc, double cutoff_hz,
                                         double rate_hz);

/// The band of that regressor for a sensor whose rates were low-passed at
/// `rates_cutoff_hz` (0: none): the same, or kLagRegressorHz where the rates
/// have content up to the noise floor (impacts: heel strikes, foot falls).
/// Unfiltered there, the derivative's noise outweighed the part of it that
/// the link sees: a common lag of 3.8 / 3.6 ms on a gait whose shank rates
/// reach Nyquist was found as 0.16 / -0.19 ms, with 10 Hz as 3.61 / 3.47
/// (simulate gait --vary --seed 2 --acc-lag 7.62,7.14, half of it given).
/// The first-order lag term holds below about 1 / (2 pi 20 ms) = 8 Hz for
/// the largest lags anyway; the rounds of compensation refine the rest.
constexpr double kLagRegressorHz = 10.0;
inline double lagRegressorCutoff(double rates_cutoff_hz) {
  return rates_cutoff_hz > 0.0 ? rates_cutoff_hz : kLagRegressorHz;
}

/// An estimate of the angular acceleration's truncation error per sample:
/// the 5-point difference minus the 3-point one (w[k+1] - w[k-1]) / (2 dt)
/// [rad/s^2]. Their gap is the 3-point stencil's leading error term
/// (dt^2/6 w''' against the 5-point one's dt^4/30 w^(5)), so it is large
/// only where the rates change faster than the sampling resolves (impacts,
/// heel strikes) and bounds the error of the 5-point value there
/// (Richardson's error estimate for two stencils). Zero at the two
/// samples next to each end.
Eigen::Matrix3Xd angularAccelerationError(const Eigen::Matrix3Xd& gyr, double dt);

/// How much of a gyro's white noise reaches its angular acceleration: the
/// std of dw per axis for a unit noise std [1/s], for the zero-phase
/// low-pass at cutoff_hz (0 = none) followed by the 5-point difference at
/// rate_hz. The root sum of squares of that processing's impulse response
/// (without a low-pass sqrt(130) / (12 dt): 95/s at 100 Hz).
double angularAccelerationNoiseGain(double cutoff_hz, double rate_hz);

/// How the angular acceleration is formed: each sensor's rates are
/// low-passed (zero-phase Butterworth) before the 5-point difference, at a
/// cut-off that follows the data unless one is given.
///
/// The rule (automatic): the signal band of a sensor ends at the highest
/// frequency where its gyro power spectrum (Welch, summed over the axes)
/// exceeds `snr` times the white-noise floor (from the still start's gyro
/// noise, 2 sigma^2 / fs per axis; without a still start, the spectrum's
/// minimum over the upper half band). The cut-off is `factor` times that
/// edge (the zero-phase filter passes 99 % of the amplitude up to 0.4 x
/// the cut-off), at least min_hz; none when it reaches 0.4 x the rate.
/// Why: the 5-point difference amplifies gyro noise in proportion to
/// frequency, and that noise in K = [w x]^2 + [dw x] biases r towards zero
/// (errors in variables: the link residual's noise grows with |r|), while a
/// fixed cut-off below the signal band distorts K r (gait has content above
/// 10 Hz, chair rises end below 4 Hz).
struct DerivativeOptions {
  /// < 0: automatic (per sensor); 0: no low-pass; > 0: this cut-off [Hz].
  double lowpass_hz = -1.0;
  double snr = 10.0;    ///< signal-band threshold over the noise floor (power)
  double factor = 2.5;  ///< cut-off / signal-band edge
  double min_hz = 2.0;  ///< lowest automatic cut-off [Hz]
  /// Each sensor's accelerometer when it was resampled from a native rate
  /// (model/sampling.hpp): its angular acceleration then gets the same
  /// kernel, so the lever term K r of the link (eq. 5) carries the band
  /// the accelerometer's samples do.
  ChannelSampling acc1, acc2;
};

/// What the spectral rule found for one sensor.
struct LowpassChoice {
  double cutoff_hz = 0.0;      ///< used; 0 = none
  double band_edge_hz = 0.0;   ///< signal band's upper edge (automatic rule)
  double noise_floor = 0.0;    ///< white-noise PSD summed over axes [(rad/s)^2/Hz]
  std::string rule;            ///< "auto", "given", "off", "auto: ..." (why none)
  /// A given cut-off below the signal band's edge: what that costs ("" if none).
  std::string warning;
};

/// A given cut-off below this fraction of the signal band's edge is refused
/// (InputError, Setting::Lowpass): the angular acceleration would be mostly
/// gone (a cut-off at a quarter of the edge keeps 99 % of the amplitude only
/// up to a tenth of the band).
inline constexpr double kMinCutoffOfBand = 0.25;

/// The automatic cut-off for one sensor's rates (bias removed or not);
/// `noise_std`: the still start's per-axis gyro noise, or empty; samples
/// [begin, end) are analysed.
LowpassChoice chooseLowpass(const Eigen::Matrix3Xd& gyr, double rate_hz,
                            const std::optional<Vec3>& noise_std, std::size_t begin,
                            const DerivativeOptions& opt = {});

/// What the estimators work from: bias-corrected rates, angular
/// accelerations and noise levels, all in the sensor frames.
struct PreparedTrial {
  Eigen::Matrix3Xd gyr1, gyr2;    ///< gyro minus the initial-still bias [rad/s]
  /// Angular acceleration [rad/s^2]: the 5-point difference of the rates
  /// low-passed as `lowpass1`, `lowpass2` say.
  Eigen::Matrix3Xd dgyr1, dgyr2;
  /// Their truncation error estimate (angularAccelerationError) [rad/s^2].
  Eigen::Matrix3Xd dgyr_err1, dgyr_err2;
  LowpassChoice lowpass1, lowpass2;
  Vec3 gyr_bias1 = Vec3::Zero(), gyr_bias2 = Vec3::Zero();  ///< removed bias [rad/s]
  double gyr_noise1 = 0.0, gyr_noise2 = 0.0;  ///< white gyro noise std, mean over axes [rad/s]
  double acc_noise1 = 0.0, acc_noise2 = 0.0;  ///< accelerometer noise std [m/s^2]
  bool from_still = false;                    ///< bias and noise come from a still period
  /// The removed bias's 1-sigma (the largest axis of the still start's
  /// SensorStillStats::gyr_bias_se) [rad/s]; 0 without a still start.
  double gyr_bias_sigma1 = 0.0, gyr_bias_sigma2 = 0.0;
};

/// Used when the trial has no still start.
inline constexpr double kDefaultGyrNoise = 0.01;  ///< [rad/s]
inline constexpr double kDefaultAccNoise = 0.1;   ///< [m/s^2]

/// Removes the gyro bias of the initial still period `still` (none: no
/// correction, default noise levels) and differentiates the rates.
PreparedTrial prepareTrial(const ImuTrial& trial, const std::optional<StillStats>& still,
                           const DerivativeOptions& derivative = {});

/// Zero-phase low-pass: a 2nd-order Butterworth run forwards and backwards
/// (4th order in magnitude, no delay). cutoff_hz <= 0 returns x unchanged.
Eigen::Matrix3Xd lowpassZeroPhase(const Eigen::Matrix3Xd& x, double cutoff_hz, double rate_hz);

/// Unit sanity checks; each warning names the option to use.
std::vector<std::string> unitWarnings(const ImuTrial& trial,
                                      const std::optional<StillStats>& still);

}  // namespace jointkin
