// jointkin: how well does the data determine a joint's relative heading,
// judged from the estimate itself?
//
// Without a magnetometer the link (paper eq. 4)
//   e_k = R_GS1,k (y1_k - b1 + K1_k r1) - R_GS2,k (y2_k - b2 + K2_k r2)
// is the only thing that ties the two sensors' headings: a rotation of
// sensor 2's orientations about the vertical by delta, Rv(delta) R_GS2,k,
// changes it only through the joint centre's horizontal acceleration. The
// profile of the link's cost along that rotation, with r1, r2, b1, b2
// re-fitted at every delta (e is affine in them: a linear least-squares
// fit), tells what the data say about the heading at the estimate:
//   J(delta) = min_theta sum_k w_k |e_k(delta, theta)|^2 + prior(theta).
// A joint whose centre stays put or moves only up and down (an ergometer's
// hip, an ankle with the foot flat on the floor) has a flat profile: every
// heading fits, the estimate's is arbitrary. A joint centre that swings
// sideways (a robot's or a pendulum's first link about a fixed base) has a
// sharp one, whatever the sensor on that first link shows on its own.
//
// Two figures come from it, both scaled by the data's own spread: the
// profile is summed per block of 2 s, and the spread of a block sum over the
// blocks (batch means) counts residuals correlated in time (model error,
// soft tissue, the angular acceleration's low-pass) as the noise they are,
// with no assumed link sigma.
// - Flatness: on a grid of headings kept 22.5 deg or more from the
//   estimate's, the least rise of the cost in units of that spread
//   (profile_min_z). Where some other heading raises it by less than one
//   spread (kHeadingFlatZ) the data do not tell the two apart; below
//   kHeadingMinZ they do so only loosely.
// - The local 1-sigma: the sandwich estimate var(J'(0)) / J''(0)^2 at the
//   estimate (central differences of 1 deg); infinite on a flat profile,
//   where it means nothing (the estimate's heading is where its start left
//   it: an ergometer's hip read 1-4 deg there against errors of 19-166).
// Each block also gets a free horizontal offset at every heading (see
// evaluate() in the .cpp): without it the milliradian tilts the estimate
// had fitted to the noise at its own heading made an ergometer's hip look
// determined. Measured (docs/validation.md, "Heading observability", 180 s):
// profile_min_z -2.2 to 0.75 on the ergometer hip and the chair-rise ankle,
// 4.9 and more on every family whose joint centre moves sideways (at half
// speed or faster), 5.9-17 on the recorded dfjimu sets.
#pragma once

#include <array>
#include <cstddef>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "jointkin/estimation/link_model.hpp"
#include "jointkin/model/sampling.hpp"
#include "jointkin/math/quaternion.hpp"

namespace jointkin {

/// The profile's length of a block (batch means) [s].
inline constexpr double kHeadingSigmaBlockS = 2.0;
/// The window of the vertical's moving mean (gravity's direction in G) [s].
inline constexpr double kHeadingVerticalS = 10.0;
/// At most this many samples enter the profile (an even stride of the trial).
inline constexpr std::size_t kHeadingSigmaMaxSamples = 10000;
/// The default refusal level (PipelineOptions::max_heading_sigma_deg) and
/// the warning level [deg].
inline constexpr double kMaxHeadingSigmaDeg = 20.0;
inline constexpr double kWarnHeadingSigmaDeg = 5.0;
/// Every heading 22.5 deg or more from the estimate's must raise the cost by
/// kHeadingMinZ times its spread over the blocks, or the heading is flagged
/// as loosely determined; below kHeadingFlatZ the profile is flat (no
/// heading that far off is told from the estimate's even at one spread)
/// and the joint is refused.
inline constexpr double kHeadingMinZ = 3.0;
inline constexpr double kHeadingFlatZ = 1.0;

/// How far the accelerometer-lag profile shifts a sensor's specific force
/// either way [trial samples] (30 ms at 100 Hz).
inline constexpr int kLagReach = 3;
/// Samples either side of each row the lag profile reads (its shifts
/// through model/sampling.hpp shiftKernel).
inline constexpr int kLagWindow = kLagReach + kShiftKernelHalf + 1;

/// The samples of one joint the profile reads (every `stride`-th sample):
/// both sensors' specific force there and at the kLagWindow trial samples
/// either side, and K = [w x]^2 + [dw x] (eq. 5).
struct HeadingSamples {
  std::vector<std::size_t> index;  ///< trial sample of each
  /// near1[kLagWindow + o]: sensor 1's specific force o trial samples on.
  std::array<Eigen::Matrix3Xd, 2 * kLagWindow + 1> near1, near2;
  std::vector<Mat3> K1, K2;
  std::size_t stride = 1;
  double dt = 0.0;  ///< the trial's step [s]
  bool empty() const { return index.empty(); }
};

/// The strided samples of a joint from its sensors' specific force, bias-
/// corrected rates and angular acceleration (3 x n each, one step dt).
HeadingSamples headingSamples(const Eigen::Matrix3Xd& y1, const Eigen::Matrix3Xd& gyr1,
                              const Eigen::Matrix3Xd& dgyr1, const Eigen::Matrix3Xd& y2,
                              const Eigen::Matrix3Xd& gyr2, const Eigen::Matrix3Xd& dgyr2,
                              double dt);

struct HeadingObservability {
  /// 1-sigma of a constant relative heading turn at the estimate [deg];
  /// infinity where the profile is flat or not curved upwards there.
  double sigma_deg = std::numeric_limits<double>::infinity();
  /// Where the link alone puts the profile's minimum, from the estimate's
  /// heading (-J'/J'') [deg].
  double offset_deg = 0.0;
  /// The least J(delta) / J(0) over delta = 22.5, 67.5, ..., 337.5 deg: below 1
  /// another heading fits the link better than the estimate's.
  double profile_min_ratio = 0.0;
  /// The least, over the same headings, of the cost's rise there in units
  /// of its spread over the blocks: small where another heading fits about
  /// as well as the estimate's.
  double profile_min_z = 0.0;
  std::size_t samples = 0, blocks = 0;
  bool computed() const { return blocks > 0; }
};

/// The profile at the estimate (orientations q1, q2 per trial sample, the
/// calibration c). Not computed (blocks = 0) with fewer than 4 blocks.
HeadingObservability headingObservability(const HeadingSamples& s, const std::vector<Quat>& q1,
                                          const std::vector<Quat>& q2, const LinkCalibration& c);

/// Each accelerometer's lag behind its own gyro, from the same link profile
/// at the estimate: the shifts of both sensors' specific force in time
/// (whole samples within kLagReach, then parabolas along and across the
/// valley of equal shifts) that fit the link best, r and the biases re-fitted. A lag L turns gravity in the
/// sensor's frame by about (w x g) L against the gyro's orientation; the
/// link sees the two sensors' difference, (w_1 - w_2) x g L for a common
/// one, wherever the joint moves.
struct AccelerometerLag {
  double lag1_s = 0.0, lag2_s = 0.0;  ///< positive: the accelerometer behind [s]
  /// The cost's drop from no shift to the best, in units of its spread
  /// over the blocks (as profile_min_z): noise below about 3 (one figure
  /// for both sensors).
  double z1 = 0.0, z2 = 0.0;
  bool estimated = false;
  bool jointly = false;  ///< the smoother's joint estimate, not the profile's
  /// With a joint estimate: the profile's own lags beside it [s].
  double profile_lag1_s = 0.0, profile_lag2_s = 0.0;
};
/// With `solved` (the smoother's lags of sensors 1 and 2, SmootherResult::
/// acc_lag_s, PipelineOptions::joint_acc_lag) those lags, with their z on
/// the profile; else the profile's own estimate.
AccelerometerLag estimateAccelerometerLag(const HeadingSamples& s, const std::vector<Quat>& q1,
                                          const std::vector<Quat>& q2, const LinkCalibration& c,
                                          const std::vector<double>& solved = {});

/// Throws InputError (Setting::MaxHeadingSigma) unless max_sigma_deg is
/// finite and >= 0 (0: no check).
void checkMaxHeadingSigma(double max_sigma_deg);

/// The verdict: throws EstimationError (Setting::MaxHeadingSigma) naming
/// `joint` ("" for a two-sensor trial) on a flat profile or a sigma above
/// max_sigma_deg (> 0; 0 checks nothing); returns a warning ("" if none)
/// when the heading is loosely determined (profile_min_z below kHeadingMinZ
/// or sigma above kWarnHeadingSigmaDeg).
std::string checkHeadingObservability(const HeadingObservability& h, double max_sigma_deg,
                                      const std::string& joint = "");

}  // namespace jointkin
