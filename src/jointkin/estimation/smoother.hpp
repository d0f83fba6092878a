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
  /// Prior std of the first segment's correction [rad/s] (1 deg/s).
  double bias_prior_sigma = 0.0175;
  /// Gyro bias random walk between segments [rad/s/sqrt(s)].
  double bias_random_walk = 1e-4;
  /// Estimate the calibration (every joint's r, every sensor's accelerometer
  /// bias) with the orientations: a 6-vector block per joint and a 3-vector
  /// per sensor in the link residuals, started from the inputs' calibration
  /// (the joint-centre fit). false =
  /// keep the inputs' calibration fixed. Off by default: over the simulated
  /// families it did not improve the angles on fast motion (gait, jogging,
  /// cycling: within 0.03 deg of the fit's r) and made them worse on slow
  /// motion (half-speed robot 0.58 -> 1.66 deg, r off by 5.6 cm), see
  /// docs/algorithms.md. `jointkin smooth --calibrate r|b|rb`.
  bool calibrate = false;
  bool fix_r = false;  ///< hold r1, r2 (given by the user)
  /// Hold b1, b2 at the inputs' values (the joint-centre fit's). Estimated
  /// with the orientations, the biases trade against a constant tilt of the
  /// relative orientation: on simulated gait with gyro noise (good grade) the
  /// joint estimate settled 0.05-0.2 m/s^2 from the truth with a 0.25-0.6 deg
  /// offset, while the orientation-free norm fit gave 0.03 m/s^2, 0.06 deg.
  bool fix_bias = false;
  /// Zero-mean prior std of r_i [m]: weak, a sensor sits within about half a
  /// metre of the joint.
  double r_prior_sigma = 0.5;
  /// Zero-mean prior std of each accelerometer bias component [m/s^2]:
  /// covers good (<= 0.05) and consumer-grade (<= 0.3) sensors. Only the
  /// combinations that the motion leaves unobserved (the relative
  /// orientation must vary for b1 and b2 to separate) rest on it.
  double acc_bias_prior_sigma = 0.2;
  /// Near-hinge motion (ChainJoint::hinge_direction): the unobservable
  /// direction of a joint's r is held at the inputs' value by a prior of
  /// hinge_sigma [m].
  double hinge_sigma = 1e-3;
  /// Stop once the relative orientations changed by less than this RMS over
  /// the samples in an iteration, none by more than ten times it (and r by
  /// < 0.1 mm, b by < 1e-3 m/s^2) [deg].
  double max_angle_change_deg = 0.01;
  /// Reaching max_iterations is accepted (with a warning) when the last
  /// iteration changed no angle by more than this [deg]; else the smoother fails.
  double accept_angle_change_deg = 0.1;
  /// 1-sigma uncertainties of the calibration (ceres::Covariance).
  bool covariance = true;
  /// The calibration is estimated by a smoother at about this rate (every
  /// m-th sample's link, the gyro steps between composed), then the full-rate
  /// smoother runs with it held; 0 = estimate it at the full rate.
  double calibration_rate_hz = 25.0;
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
  /// 15 with Ceres' default 1e4).
  double initial_trust_radius = 1e8;
  /// Ceres: stop when an iteration lowers the cost by less than this
  /// fraction (1e-6: 3-4 iterations from the filter start; the angles change
  /// by < 0.001 deg after that on simulated gait).
  double function_tolerance = 1e-5;
  /// Also stop when an iteration lowers the cost by less than this, in
  /// units of 1/2 chi^2 (one unit of log-likelihood).
  double min_cost_decrease = 1.0;
  int threads = 0;                             ///< 0 = all cores
  bool banded_ordering = true;                 ///< time-ordered elimination
  std::string sparse_library = "suitesparse";  ///< suitesparse | cxsparse | eigen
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
  int calibration_iterations = 0;    ///< of the reduced-rate calibration solve
  double calibration_rate_hz = 0.0;  ///< its rate (0: estimated at the full rate)
  double solved_rate_hz = 0.0;       ///< the rate solved at when decimated (max_rate_hz), else 0
  /// Its covariance in ChainCalibration::stacked() order (two sensors: r1,
  /// r2, b1, b2), zero rows for held parts; empty (0x0) when not computed.
  Eigen::MatrixXd calibration_covariance;
  /// Largest change of a relative orientation in the last iteration [deg].
  double last_angle_change_deg = 0.0;
  int windows = 1;           ///< solves the trial was split into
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
