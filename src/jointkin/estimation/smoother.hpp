// jointkin: Opt.-algorithm 2 of the paper, optimisation-based smoothing over
// all samples, as one Ceres problem:
//
//   min  sum_i |e_init,i|^2 + sum_i sum_t |e_w,i,t|^2 + sum_j sum_t rho(|e_link,j,t|^2)   (eq. 8)
//
// over the orientations q_GSi[t] of every sensor i (ceres::QuaternionManifold,
// w-first), one link residual per joint j (eq. 4 between its parent and
// child sensor), residuals in smoother_residuals.hpp, rho a robust loss on
// the links only. Two sensors and one joint are the paper's problem; a chain
// or tree of N sensors adds a link per joint ("the model can easily be
// scaled", paper sec. VI). The prior sits on the first sensor's q[0] alone:
// it fixes the free global rotation (gauge) without pulling the relative
// orientations, which are what is estimated.
// The normal equations are block-banded in time; the parameter blocks are
// handed to the sparse Cholesky in time order (one ordering group per
// sample), which keeps the factor banded.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "jointkin/estimation/chain_inputs.hpp"

namespace jointkin {

using Vec6 = Eigen::Matrix<double, 6, 1>;
using Mat6 = Eigen::Matrix<double, 6, 6>;

/// The shortest gyro-bias segment accepted [s].
inline constexpr double kMinBiasSegment = 1.0;

struct SmootherOptions {
  /// Link noise std [m/s^2]; 0 = estimate it per joint from the link
  /// residuals at the starting point (1.4826 x their median absolute value,
  /// per component).
  double link_sigma = 0.0;
  /// Per joint, overriding link_sigma when not empty (the windowed solve
  /// estimates them once on the whole trial).
  std::vector<double> link_sigmas;
  std::string loss = "huber";  ///< huber | cauchy | none (on the link residuals)
  /// Robust scale in units of sigma_link: a link residual beyond 3 sigma
  /// (3 % of Gaussian 3-D residuals) is down-weighted as an outlier.
  double loss_scale = 3.0;
  double init_sigma = 1e-3;  ///< prior std on q_GS1[0] [rad] (gauge)
  /// Estimate a correction of each sensor's gyro bias, piecewise constant
  /// over segments of this length [s]; 0 = off (bias from the still start only).
  double bias_segment_s = 60.0;
  /// Prior std of the first segment's correction [rad/s] (1 deg/s) when the
  /// still start did not measure the bias (SensorSteps::gyr_bias_sigma 0),
  /// and its cap. With a still start the prior is what that measurement and
  /// the random walk since leave open (sqrt(s^2 + q^2 (t0 + L/3)): 5e-4
  /// rad/s for good-grade sensors after a 5-s start). With 1 deg/s
  /// throughout, the first correction traded against the accelerometer
  /// biases: simulated robot motion (20 seeds, 180 s, true r given) came out
  /// worse than the filter on 3 seeds (0.15 against 0.11 deg); p90 with r
  /// estimated, robot 0.219 -> 0.128, chair rises 0.498 -> 0.462 deg
  /// (docs/validation.md).
  double bias_prior_sigma = 0.0175;
  /// false = bias_prior_sigma also after a still start (the rule before).
  bool bias_prior_from_still = true;
  /// Gyro bias random walk between segments [rad/s/sqrt(s)].
  double bias_random_walk = 1e-4;
  /// Estimate the calibration (every joint's r, every sensor's accelerometer
  /// bias) with the orientations: a 6-vector block per joint and a 3-vector
  /// per sensor in the link residuals (the full 3-D link, eq. 4), started
  /// from the inputs' calibration (the joint-centre fit). false = keep the
  /// inputs' calibration fixed. On by default: over the randomised simulated
  /// families (docs/validation.md, 20 seeds) it took the 90th percentile of
  /// gait from 0.23 to 0.08 deg, cycling from 0.96 to 0.22, consumer-grade
  /// gait from 1.36 to 0.44; it needs link_derivative_noise (without it the
  /// biases settled 0.1-0.6 m/s^2 off on gait and jogging) and
  /// weak_bias_sigma (without it consumer-grade chair rises went from 3.4
  /// to 13 deg, 10 seeds).
  /// `jointkin smooth --calibrate rb|r|b|none`.
  bool calibrate = true;
  bool fix_r = false;  ///< hold r1, r2 (given by the user)
  /// Hold b1, b2 at the inputs' values (the joint-centre fit's, or given).
  /// Estimated with the orientations, the biases can trade against a
  /// constant offset of the relative orientation; link_derivative_noise and
  /// weak_bias_sigma keep that trade out (docs/algorithms.md).
  bool fix_bias = false;
  /// Zero-mean prior std of r_i [m]: weak, a sensor sits within about half a
  /// metre of the joint.
  double r_prior_sigma = 0.5;
  /// Zero-mean prior std of each accelerometer bias component [m/s^2]:
  /// covers good (<= 0.05) and consumer-grade (<= 0.3) sensors. Only the
  /// combinations that the motion leaves unobserved (the relative
  /// orientation must vary for b1 and b2 to separate) rest on it.
  double acc_bias_prior_sigma = 0.2;
  /// Estimate each accelerometer's lag behind its own gyro with the
  /// calibration (LaggedLinkCost; only where the calibration is estimated),
  /// zero-mean prior acc_lag_prior_sigma_s [s]: the lag of a time-varying
  /// K r and gravity direction that the link sees, estimated jointly with
  /// the orientations that would otherwise absorb part of it
  /// (SmootherResult::acc_lag_s).
  bool estimate_acc_lag = false;
  double acc_lag_prior_sigma_s = 0.02;
  /// Near-hinge motion (ChainJoint::hinge_direction): the direction of a
  /// joint's r that the joint-centre fit found (nearly) unobservable is
  /// kept near the inputs' value (the point on the axis closest to the
  /// sensors) by a prior of hinge_sigma [m]. Not a hold: where the motion is
  /// near a hinge but not one, the link sees that direction weakly, and the
  /// closest point is not the joint centre (a sensor's lateral distance from
  /// the knee's midline, centimetres); held there at 1 mm, the biases and the
  /// relative tilt took up the difference. Measured (simulate --vary, 20
  /// seeds of 180 s; 1 mm against 5 cm): ergometer cycling with noise-free
  /// gyros (the fit then calls it near-hinge) p90 0.89 against 0.20 deg;
  /// consumer-grade chair rises median 1.37 against 1.08 deg, r p90 18 against
  /// 3.9 cm, the filter's p90 3.9 against 3.4; every other family, an exact
  /// hinge (--dof 1) and the recorded sets unchanged. On an exact hinge the
  /// direction does not enter the link, so the prior alone sets it.
  double hinge_sigma = 0.05;
  /// The link's noise includes the angular acceleration's error: each
  /// sample's sigma^2 is sigma_link^2 + |dw_err_p x r_p|^2 + |dw_err_c x
  /// r_c|^2 (linkDerivativeVariance, the 5- minus the 3-point difference as
  /// dw's error estimate). Where the sampling does not resolve the rates
  /// (heel strikes, impacts) the lever term [dw x] r is wrong by metres per
  /// second squared, always in the same sense at the same gait phase; with
  /// equal weights those samples pulled the estimated biases 0.1-0.6 m/s^2
  /// off on simulated gait and jogging (docs/algorithms.md).
  bool link_derivative_noise = true;
  /// A direction of a joint's two accelerometer biases (b_parent, b_child)
  /// that its link determines worse than this (1-sigma [m/s^2] from one
  /// minute of the trial's average link information at 100 Hz, white link
  /// noise, a constant offset of the child's orientation free:
  /// weakBiasDirections) is held at its start value (the joint-centre
  /// fit's) with a prior of weak_bias_hold_sigma. Quasi-static motion (chair
  /// rises) leaves such directions: there the biases trade against the
  /// relative orientation and the link cannot tell them apart. Measured
  /// (simulated families, 180 s, seeds 1-10): chair rises' weakest
  /// direction 0.07-0.15 and their next 0.036-0.064, cycling's weakest
  /// 0.018-0.038, gait and jogging below 0.02, robot and arbitrary motion
  /// below 0.01, the recorded 1-DoF sets' hinge combination 0.17-0.25.
  /// Over 20 seeds per family (p90), 0.04 against 0.03: chair rises 0.51
  /// against 0.59 deg, cycling 0.22 against 0.24, consumer-grade gait 0.44
  /// against 0.54, consumer-grade chair rises 4.6 against 4.1 (measured with
  /// the G-frame residuals, before linkResidualInS1; 3.7 with the
  /// fit's biases held throughout; 13 with no hold, 10 seeds). 0 = hold none.
  double weak_bias_sigma = 0.04;
  double weak_bias_hold_sigma = 1e-3;
  /// Stop once the relative orientations changed by less than this RMS over
  /// the samples in an iteration, none by more than ten times it (and r by
  /// < 0.1 mm, b by < 1e-3 m/s^2) [deg].
  double max_angle_change_deg = 0.01;
  /// Reaching max_iterations is accepted (with a warning) when the last
  /// iteration changed no angle by more than this [deg]; else the smoother fails.
  double accept_angle_change_deg = 0.1;
  /// 1-sigma uncertainties of the calibration: the Gauss-Newton information
  /// at the solution marginalised onto the calibration blocks (a block
  /// elimination in time order).
  bool covariance = true;
  /// Compute them with ceres::Covariance (sparse QR of the Jacobian)
  /// instead: the same numbers in more than twice the time; the tests'
  /// reference.
  bool covariance_by_ceres = false;
  /// The calibration is estimated by a smoother at about this rate (every
  /// m-th sample's link, the gyro steps between composed), then the full-rate
  /// smoother runs with it held; 0 = estimate it at the full rate. 50 Hz:
  /// at 25 Hz cycling's 90th percentile was 0.27 deg against 0.10 (10 seeds),
  /// at the full rate no better than 50 Hz in twice the time.
  double calibration_rate_hz = 50.0;
  /// Trials sampled faster are smoothed at every m-th sample (the smallest m
  /// that brings the rate to this or below; the gyro steps between composed)
  /// and interpolated along the gyro to every sample [Hz]; 0 = never.
  double max_rate_hz = 200.0;
  /// After the reduced-rate solve, smooth at the full rate with the
  /// calibration held; false = the reduced solution, interpolated along the
  /// gyro steps, is the answer.
  bool refine_full_rate = true;
  int max_iterations = 100;
  /// Ceres' initial trust-region radius: large = start with Gauss-Newton
  /// steps (3 iterations from the filter start on a 7-min gait trial, against
  /// 15 with Ceres' default 1e4). LM's damping is diag(J^T J) / radius, and
  /// the diagonal of the gyro and link terms is large: at 1e8 it still damped
  /// the nearly flat directions (a heading turn of all sensors growing with
  /// time, bias directions), whose steps then grew 3x per iteration (a
  /// 7-min cycling window: 8 iterations, the sensors' headings turned by
  /// up to 23 deg in one). 1e16 is Gauss-Newton until a step fails
  /// (docs/algorithms.md).
  double initial_trust_radius = 1e16;
  /// Ceres: stop when an iteration lowers the cost by less than this
  /// fraction: 1e-5 since the first version, whose note here said 1e-6 (3-4
  /// iterations from the filter start, the angles changing by < 0.001 deg
  /// after that on simulated gait; not measured again). The angle-change
  /// rule, max_angle_change_deg, stops solves too: USER_SUCCESS in the log.
  double function_tolerance = 1e-5;
  /// Also stop when an iteration lowers the cost by less than this, in
  /// units of 1/2 chi^2 (one unit of log-likelihood).
  double min_cost_decrease = 1.0;
  int threads = 0;                             ///< 0 = all cores
  bool banded_ordering = true;                 ///< time-ordered elimination
  /// Sparse Cholesky: auto (Eigen for the calibration solve of 4+ sensors,
  /// SuiteSparse otherwise; the same solution) | suitesparse | cxsparse | eigen
  std::string sparse_library = "auto";
  /// Trials longer than window_s + 2 margin_s are smoothed in consecutive
  /// windows (cores of window_s, each solved with margin_s of data on both
  /// sides), so memory stays bounded and time linear; 0 = one solve always.
  double window_s = 600.0;
  double margin_s = 30.0;
  /// With several cores, a trial is also split when every core then gets at
  /// least this much of it [s]; the windows are solved in parallel, one
  /// core each (0 = only split for length).
  double min_parallel_core_s = 120.0;
  std::string log_label;  ///< prefix of the progress log lines
};

/// The directions of one joint's biases (b_parent; b_child), strongest
/// first (columns), their 1-sigma from the link alone, and how many of the
/// weakest are held (sigma above the limit).
struct WeakBiasAnalysis {
  Mat6 directions = Mat6::Identity();
  Vec6 sigma = Vec6::Zero();  ///< [m/s^2]
  /// Per direction: the constant offset of the child's orientation [deg]
  /// that best absorbs a bias error of 0.1 m/s^2 along it (what such an
  /// error does to the joint angles where the link cannot tell them apart).
  Vec6 offset_deg = Vec6::Zero();
  int held = 0;
};

/// For the log and the report, one sentence per joint whose motion left
/// bias directions undetermined (held): how many, how well the link saw
/// them and what an error along them does to the angles; joints with none
/// held give none. joint_names (chains) prefix each; empty for two sensors.
std::vector<std::string> weakBiasWarnings(const std::vector<WeakBiasAnalysis>& weak,
                                          const std::vector<std::string>& joint_names = {});

/// Joint j's bias directions from its link at the orientations q (per
/// sensor, per sample), each sample weighted by weight[k]^2 (1/sigma_k^2),
/// the information multiplied by info_scale; directions with sigma >
/// max_sigma are counted as held. See SmootherOptions::weak_bias_sigma.
WeakBiasAnalysis weakBiasDirections(const ChainInputs& in, std::size_t j,
                                    const std::vector<std::vector<Quat>>& q,
                                    const std::vector<double>& weight, double info_scale,
                                    double max_sigma);

/// What the smoother estimates with the orientations: "none" (the inputs'
/// calibration held), "r", "b" (accelerometer biases) or "rb", into
/// calibrate, fix_r and fix_bias. Throws InputError for another value.
void setCalibrationMode(SmootherOptions& options, const std::string& mode);

struct SmootherResult {
  std::vector<std::vector<Quat>> q_GS;  ///< per sensor, per sample
  int iterations = 0;
  double initial_cost = 0.0, final_cost = 0.0;
  std::string termination;  ///< Ceres' termination type
  std::string message;      ///< Ceres' message
  bool converged = false;
  std::vector<double> link_sigma;  ///< used, per joint [m/s^2]
  std::vector<double> gyr_sigma;   ///< used, per sensor [rad/s]
  /// Estimated gyro-bias corrections per sensor and segment (empty when off) [rad/s].
  std::vector<std::vector<Vec3>> bias_correction;
  std::size_t outliers = 0;  ///< link residuals beyond the loss scale at the end (all joints)
  /// The calibration at the end (the inputs' when not estimated).
  ChainCalibration calibration;
  bool calibrated = false;  ///< estimated by the smoother
  /// Per sensor: its accelerometer's lag behind its gyro from the
  /// calibration solve (SmootherOptions::estimate_acc_lag), positive: the
  /// accelerometer behind [s]; empty when not estimated. Windows: their
  /// mean weighted by their cores' lengths.
  std::vector<double> acc_lag_s;
  int calibration_iterations = 0;    ///< of the reduced-rate calibration solve
  double calibration_rate_hz = 0.0;  ///< its rate (0: estimated at the full rate)
  double solved_rate_hz = 0.0;       ///< the rate solved at when decimated (max_rate_hz), else 0
  /// Its covariance in ChainCalibration::stacked() order (two sensors: r1,
  /// r2, b1, b2), zero rows for held parts; empty (0x0) when not computed.
  Eigen::MatrixXd calibration_covariance;
  /// Per joint: its biases' directions from the link and those held
  /// (empty when the biases were not estimated).
  std::vector<WeakBiasAnalysis> weak_bias;
  /// Largest change of a relative orientation in the last iteration [deg].
  double last_angle_change_deg = 0.0;
  int windows = 1;           ///< solves the trial was split into
  /// Iterations of the solve that estimated the calibration: the
  /// reduced-rate one's, or this solve's when it was at the full rate.
  int calibrationSolveIterations() const {
    return calibration_iterations > 0 ? calibration_iterations : iterations;
  }
  double time_setup_s = 0.0, time_solve_s = 0.0;
  double time_linear_solver_s = 0.0, time_jacobian_s = 0.0, time_preprocessor_s = 0.0;
};

/// Smooths from the starting orientations q0[i] of every sensor (one per
/// sample). gyr_noise[i]: sensor i's gyro noise std [rad/s]. Throws
/// EstimationError when Ceres fails or the result is not finite.
SmootherResult runSmoother(const ChainInputs& in, const std::vector<double>& gyr_noise,
                           const std::vector<std::vector<Quat>>& q0,
                           const SmootherOptions& options = {});

/// runSmoother over overlapping windows when the trial is longer than
/// options.window_s + 2 options.margin_s, or long enough to give every core
/// options.min_parallel_core_s (else one solve); at a reduced rate first
/// when options.max_rate_hz or the calibration's rate ask for it. Windows are
/// solved in parallel; their free global rotations are matched at each
/// join, so the orientations stay continuous (the relative orientations do
/// not depend on them).
SmootherResult runSmootherWindowed(const ChainInputs& in, const std::vector<double>& gyr_noise,
                                   const std::vector<std::vector<Quat>>& q0,
                                   const SmootherOptions& options = {});

/// One calibration from several windows' estimates: information-weighted
/// by their covariances when all have one, else the mean.
void combineCalibrations(const std::vector<ChainCalibration>& cals,
                         const std::vector<Eigen::MatrixXd>& covs, ChainCalibration* out,
                         Eigen::MatrixXd* out_cov);

/// 1.4826 x the median absolute link residual component of joint j at the
/// orientations q [m/s^2].
double robustLinkSigma(const ChainInputs& in, std::size_t j, const std::vector<std::vector<Quat>>& q);

}  // namespace jointkin
