// jointkin: Opt.-algorithm 2 of the paper, optimisation-based smoothing over
// all samples, as one Ceres problem:
//
//   min  sum_i |e_init,i|^2 + sum_i sum_t |e_w,i,t|^2 + sum_t rho(|e_link,t|^2)     (eq. 8)
//
// over q_GS1[t], q_GS2[t] (ceres::QuaternionManifold, w-first), residuals in
// smoother_residuals.hpp, rho a robust loss on the link only. The prior sits
// on q_GS1[0] alone: it fixes the free global rotation (gauge) without
// pulling the relative orientation, which is what is estimated.
// The normal equations are block-banded in time; the parameter blocks are
// handed to the sparse Cholesky in time order (one ordering group per
// sample), which keeps the factor banded.
#pragma once

#include <string>
#include <vector>

#include "jointkin/estimation/link_model.hpp"

namespace jointkin {

struct SmootherOptions {
  /// Link noise std [m/s^2]; 0 = estimate it from the link residuals at the
  /// starting point (1.4826 x their median absolute value, per component).
  double link_sigma = 0.0;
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
  int max_iterations = 50;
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

struct SmootherResult {
  std::vector<Quat> q_GS1, q_GS2;
  int iterations = 0;
  double initial_cost = 0.0, final_cost = 0.0;
  std::string termination;  ///< Ceres' termination type
  std::string message;      ///< Ceres' message
  bool converged = false;
  double link_sigma = 0.0;                    ///< used [m/s^2]
  double gyr_sigma1 = 0.0, gyr_sigma2 = 0.0;  ///< used [rad/s]
  /// Estimated bias corrections per segment (empty when off) [rad/s].
  std::vector<Vec3> bias_correction1, bias_correction2;
  std::size_t outliers = 0;  ///< link residuals beyond the loss scale at the end
  int windows = 1;           ///< solves the trial was split into
  double time_setup_s = 0.0, time_solve_s = 0.0;
  double time_linear_solver_s = 0.0, time_jacobian_s = 0.0, time_preprocessor_s = 0.0;
};

/// Smooths from the starting orientations q1_0, q2_0 (one per sample).
/// gyr_noise_i: gyro noise std per sensor [rad/s]. Throws EstimationError
/// when Ceres fails or the result is not finite.
SmootherResult runSmoother(const LinkInputs& in, double gyr_noise1, double gyr_noise2,
                           const std::vector<Quat>& q1_0, const std::vector<Quat>& q2_0,
                           const SmootherOptions& options = {});

/// runSmoother over overlapping windows when the trial is longer than
/// options.window_s + 2 options.margin_s, or long enough to give every core
/// options.min_parallel_core_s (else one solve). Windows are solved in
/// parallel; their free global rotations are matched at each join, so
/// q_GS1/q_GS2 stay continuous (the relative orientation does not depend on
/// them).
SmootherResult runSmootherWindowed(const LinkInputs& in, double gyr_noise1, double gyr_noise2,
                                   const std::vector<Quat>& q1_0, const std::vector<Quat>& q2_0,
                                   const SmootherOptions& options = {});

/// Samples [begin, end) of the link inputs.
LinkInputs sliceLinkInputs(const LinkInputs& in, std::size_t begin, std::size_t end);

/// 1.4826 x the median absolute link residual component at (q1, q2) [m/s^2].
double robustLinkSigma(const LinkInputs& in, const std::vector<Quat>& q1,
                       const std::vector<Quat>& q2);

}  // namespace jointkin
