// jointkin: does a joint's motion determine the two sensors' relative
// heading (their rotation about the vertical)?
//
// Without a magnetometer the link (paper eq. 4) ties the two headings only
// through the joint centre's horizontal acceleration: where the centre
// stays put, or moves only up and down, both sensors see gravity alone
// there, and any relative rotation about the vertical fits as well as the
// true one. The smoother then returns whatever heading its start had (a
// hip on an ergometer saddle: 24-156 deg off on simulated trials; an ankle
// with the foot flat on the floor during chair rises: up to 159 deg), and
// the fit at that wrong heading looks excellent, because the r and biases
// that went with it make up a horizontal acceleration of their own.
//
// The test below therefore uses only one sensor's own readings, never the
// joint's estimate. Over windows of 2 s the sensor's gyro carries each
// sample's specific force into the window's first frame; the window's
// vertical is the mean direction there. For any point of the segment (r),
// accelerometer bias (b) and gyro-bias correction per 30 s (w: a gyro-bias
// error tilts the window's frame and leaks gravity into the horizontal),
// the point's horizontal specific force is
// h_k = P_w (R_k (y_k - b + K_k r) + [v_k x] D_k w), K = [w x]^2 + [dw x]
// (eq. 5). The r, b and w that make the slow part of h (averaged over
// 0.25 s) the smallest are found by linear least squares. Then
//   excitation = E_slow / E_all - 1 / B
// (B: the samples averaged): E_all is that point's horizontal energy at the
// full rate, E_slow the averaged one. White noise contributes 1/B of
// E_all to E_slow, so the excitation is near 0 when the only horizontal
// acceleration left is noise, and it approaches 1 when it is slow motion.
// The joint centre is one such point of both segments, so the larger of
// the two sensors' values bounds what the link can see.
//
// Measured (docs/algorithms.md, Pipeline step 2): 0.000-0.061 where the
// joint centre stays put (ergometer hip, chair-rise ankle, both grades);
// the larger side 0.15-0.92 on 240 randomised two-sensor trials (jogging
// lowest: much of its motion is faster than the average) and 0.215-0.55 on
// the recorded dfjimu sets.
#pragma once

#include <string>

#include <Eigen/Core>

namespace jointkin {

struct ImuTrial;
struct PreparedTrial;

/// The averaging of the slow horizontal acceleration and the windows the
/// gyro carries the specific force over [s].
inline constexpr double kHeadingBlockS = 0.25;
inline constexpr double kHeadingWindowS = 2.0;
/// The fit's gyro-bias corrections: one per segment of this length [s].
inline constexpr double kHeadingSegmentS = 30.0;
/// The default least excitation (PipelineOptions::min_heading_excitation):
/// 0, no screen. Fitted on the project's own simulated families (0.061 vs
/// 0.15), a threshold refused a fixed-base robot arm and recorded pendulum
/// trials whose heading the estimate determines to a degree; the refusal
/// is now the estimate's own heading sigma's (heading_observability.hpp).
inline constexpr double kMinHeadingExcitation = 0.0;

/// One sensor's excitation (see above) from its specific force `acc`, its
/// bias-corrected rates `gyr` and angular acceleration `dgyr` (3 x n) at the
/// step dt [s]. 0 when the trial is shorter than one window.
double sensorHeadingExcitation(const Eigen::Matrix3Xd& acc, const Eigen::Matrix3Xd& gyr,
                               const Eigen::Matrix3Xd& dgyr, double dt);

struct HeadingExcitation {
  double sensor1 = 0.0, sensor2 = 0.0;
  double best() const { return sensor1 > sensor2 ? sensor1 : sensor2; }
};

/// Both sensors' excitation of a prepared two-sensor trial.
HeadingExcitation headingExcitation(const ImuTrial& trial, const PreparedTrial& prep);

/// Throws InputError (Setting::MinHeadingExcitation) unless min_excitation
/// is finite and >= 0 (the option's check, before any computation).
void checkMinHeadingExcitation(double min_excitation);

/// Throws EstimationError (Setting::MinHeadingExcitation) when neither
/// sensor reaches `min_excitation`; min_excitation <= 0 checks nothing.
void checkHeadingExcitation(const HeadingExcitation& h, double min_excitation);

}  // namespace jointkin
