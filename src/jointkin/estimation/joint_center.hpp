// jointkin: joint-centre vectors r1, r2 from the inertial data (Seel et al.,
// "IMU-based joint angle measurement for gait analysis", Sensors 2014, and
// Seel, Schauer, Raisch, ICRA 2012), as used by the paper's step 1.
//
// For rigid segments the joint centre has one acceleration; seen from the two
// sensors its magnitude is the same:
//   || y_a1 + K1 r1 || = || y_a2 + K2 r2 ||,   K_i = [w_i x]^2 + [dw_i x]
// (docs/conventions.md sign: r_i from sensor i to the joint centre, frame S_i).
// r = (r1, r2) minimises the robust sum of squared differences of the norms
// over a well-spread subset of the excited samples.
//
// Near-hinge joints: every point on the axis satisfies the constraint, so the
// problem's weakest direction is (j1, j2), the axis in both sensor frames.
// It is detected from the conditioning, and r is moved along it to the point
// closest to the sensors (minimum |r1|^2 + |r2|^2), Seel et al.'s choice.
#pragma once

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "jointkin/io/json_file.hpp"
#include "jointkin/math/quaternion.hpp"
#include "jointkin/model/imu_trial.hpp"
#include "jointkin/model/preprocess.hpp"

namespace jointkin {

using Vec6 = Eigen::Matrix<double, 6, 1>;

struct JointCenterOptions {
  std::size_t max_samples = 3000;  ///< size of the well-spread subset
  /// Zero-phase low-pass of specific force and rates before differencing
  /// [Hz]: < 0 = chosen per trial by cross-validation (the candidate cut-off
  /// whose fit on half the samples leaves the smallest robust residual on the
  /// other half), 0 = off, > 0 = this cut-off.
  double lowpass_hz = -1.0;
  /// Loss of the final fit: cauchy | huber | none. Cauchy by default: its
  /// influence falls to zero for gross outliers, while Huber's stays
  /// constant, and impacts (heel strikes) all push the accelerometer biases
  /// the same way; 1 % of 20 m/s^2 spikes moved the biases by 0.2 m/s^2 and
  /// the angles by 1 deg with Huber, 0.1 deg with Cauchy (simulated gait).
  std::string loss = "cauchy";
  /// Robust loss scale [m/s^2]; 0 = automatic: the robust (MAD) spread of
  /// the residuals of a first fit times 2.385 (Cauchy) or 1.345 (Huber), the
  /// constants with 95 % efficiency for Gaussian noise.
  double loss_scale = 0.0;
  int starts = 8;                         ///< start points of the non-convex problem
  unsigned long long start_seed = 12345;  ///< seed of the random start points
  /// Estimate constant accelerometer biases b1, b2 along with r, with a
  /// zero-mean prior of this std [m/s^2]; 0 = assume none. An uncorrected
  /// bias of 0.03 m/s^2 moves r by centimetres on slow motion. 0.5 covers
  /// the zero-g offsets of consumer MEMS (about +-50 mg); a tighter 0.2 was
  /// better on cycling and jogging but worse on gait, chair rises, the robot,
  /// consumer grade and the recorded sets (docs/algorithms.md).
  double acc_bias_sigma = 0.5;
  /// Hinge test: the weakest direction's singular value relative to the
  /// next one (sigma_6 / sigma_5) below this means one unobservable direction:
  /// its uncertainty is more than 5x that of any other. (Measured: hinge
  /// joints 0.02-0.17, 2- and 3-DoF joints 0.25-0.93, simulated and recorded.)
  double hinge_ratio = 0.2;
  /// Given joint-centre vectors: held fixed, only the accelerometer biases
  /// are estimated (one start, no hinge handling).
  std::optional<Vec3> fixed_r1, fixed_r2;
  /// Minimum number of excited samples.
  std::size_t min_samples = 100;
};

struct JointCenterResult {
  Vec3 r1 = Vec3::Zero(), r2 = Vec3::Zero();    ///< [m], sensor frames
  double initial_cost = 0.0, final_cost = 0.0;  ///< Ceres cost of the chosen start
  double rms_residual = 0.0;                    ///< RMS of | |a_jc1| - |a_jc2| | at r [m/s^2]
  Vec3 acc_bias1 = Vec3::Zero(), acc_bias2 = Vec3::Zero();  ///< estimated [m/s^2]
  double loss_scale = 0.0;                                  ///< robust scale used [m/s^2]
  std::size_t candidates = 0;                               ///< excited samples
  std::size_t samples_used = 0;
  int iterations = 0;
  /// sqrt of the eigenvalues of the information matrix of r (biases
  /// marginalised), descending: the singular values of the whitened Jacobian.
  Vec6 singular_values = Vec6::Zero();
  double condition_number = 0.0;                    ///< sigma_1 / sigma_6
  Vec6 weakest_direction = Vec6::Zero();            ///< eigenvector of sigma_6 (r1, r2 stacked)
  bool hinge = false;                               ///< one direction unobservable
  Vec3 axis1 = Vec3::Zero(), axis2 = Vec3::Zero();  ///< hinge axis in S1, S2 (unit) if hinge
  double lowpass_hz = 0.0;  ///< cut-off used [Hz]; 0 = none
  /// Cross-validation: (candidate cut-off [Hz], held-out robust spread [m/s^2]).
  std::vector<std::pair<double, double>> lowpass_scores;
  double time_s = 0.0;
  std::vector<std::string> warnings;
};

/// Estimates r1, r2 from a prepared trial. Throws EstimationError when the
/// motion has too little excitation to determine them.
JointCenterResult estimateJointCenter(const ImuTrial& trial, const PreparedTrial& prep,
                                      const JointCenterOptions& options = {});

/// The result as the JSON object of `jointkin joint-center` and of reports.
Json jointCenterJson(const JointCenterResult& result);

/// The residual |y_a1 + K1 r1| - |y_a2 + K2 r2| of one sample (for tests
/// and for scoring a given r).
double jointCenterResidual(const Vec3& a1, const Vec3& w1, const Vec3& dw1, const Vec3& a2,
                           const Vec3& w2, const Vec3& dw2, const Vec3& r1, const Vec3& r2);

}  // namespace jointkin
