// jointkin: anatomical knee angles from the two sensors alone.
//
// Joint coordinate system of Grood & Suntay (1983, J. Biomech. Eng. 105:136),
// the ISB's recommendation for the knee: flexion about the femur's
// medio-lateral axis e1, ab/adduction about the floating axis e2 (normal to
// e1 and e3), internal/external rotation about the tibia's long axis e3.
// With segment frames x anterior, y to the LEFT, z proximal (up) on both
// the femur (F) and the tibia (T), this is the intrinsic Cardan sequence
//   R_FT = Ry(a) Rx(b) Rz(c),
// flexion = a (the distal tibia moves backwards), and for a right knee
// adduction (varus) = b, internal rotation = c; for a left knee b and c
// change sign (mirrored, docs/conventions.md). Zero is the calibration pose.
//
// Functional calibration: the femur frame in sensor 1 from the data,
//  - z_F: the direction of gravity seen by sensor 1 in an upright standing
//    pose (the still start, or a given window), accelerometer bias removed;
//  - y_F: the flexion axis j1 made normal to z_F. j1 is the principal axis
//    of the relative angular velocity w_rel = R_S1S2 w2 - w1 in S1 (for a
//    hinge it is the axis itself; cf. Seel et al. 2012, Sensors 12:6891,
//    who fit |w1 x j1| = |w2 x j2| from gyros alone, which jointkin does not
//    need because it has the drift-free R_S1S2);
//  - the sign of j1: the knee flexes from the standing pose (flexion's range
//    lies mostly above 0, |95th percentile| >= |5th percentile|).
// The tibia frame is the femur frame carried through the pose's relative
// orientation, R_S2T = R_S2S1(pose) R_S1F, so all three angles are 0 there
// (smoother). For a causal filter, whose start-up is its least certain part,
// it is carried through the relative orientation in the same posture later
// (still periods 10 s or more after the pose with gravity within 3 deg of
// the pose's in both sensors); without one it is built as the femur's: z_T
// from the pose's gravity in S2, y_T the principal axis of the relative
// angular velocity in S2 made normal to z_T (its sign from the femur's axis
// carried through the whole trial).
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "jointkin/io/json_file.hpp"
#include "jointkin/math/quaternion.hpp"
#include "jointkin/model/imu_trial.hpp"

namespace jointkin {

enum class Side { Right, Left };

/// "right" / "left"; throws InputError (Setting::Side) otherwise.
Side parseSide(const std::string& name);
const char* sideName(Side side);

/// (flexion, adduction, internal rotation) [rad] of the femur-to-tibia
/// rotation R_FT in the frames above, with the signs of `side`.
Vec3 kneeAngles(const Mat3& R_FT, Side side);

struct KneeCalibration {
  Side side = Side::Right;
  /// The flexion axis in S1 and S2 (unit, left-pointing): the femur's and
  /// the tibia's y axes, i.e. the principal axis made normal to the pose's
  /// gravity (S1) and carried through the pose (S2).
  Vec3 j1 = Vec3::UnitY(), j2 = Vec3::UnitY();
  /// The principal axes of the relative angular velocity in S1 and in S2.
  Vec3 j1_principal = Vec3::UnitY(), j2_principal = Vec3::UnitY();
  Quat q_S1F = Quat::Identity(), q_S2T = Quat::Identity();  ///< femur / tibia frame in S1 / S2
  double pose_begin_s = 0, pose_end_s = 0;
  std::string pose_source;  ///< "still start" or "given"
  std::string tibia_frame;  ///< "carried through the pose" (or its posture later) or "gravity and axis in S2"
  bool upright_required = true;  ///< KneeCalibrationOptions::require_upright
  // How well it is determined:
  double axis_spread_deg = 0;     ///< RMS direction of w_rel off j1 (0 for a pure hinge)
  double axis_split_half_deg = 0; ///< angle between j1 from each half of the samples
  double axis_excitation_deg_s = 0;  ///< RMS relative rate about j1
  std::size_t axis_samples = 0;      ///< samples that fit j1
  double axis_tilt_deg = 0;    ///< elevation of j1 above the horizontal in the pose (0 ideal)
  double pose_rate_deg_s = 0;  ///< RMS gyro rate in the pose (0 when still)
  /// Angles of the sensor-to-knee vectors from the segments' long axes in
  /// the pose (r1 from -z_F, r2 from +z_T, in the sagittal plane): small
  /// when the pose is an upright stand with the sensors on their segments.
  double thigh_vector_deg = 0, shank_vector_deg = 0;
  std::vector<std::string> warnings;
};

struct KneeCalibrationOptions {
  Side side = Side::Right;
  /// The upright standing pose [s] (start, end); nullopt = the still start.
  std::optional<std::pair<double, double>> pose;
  double still_s = 0.0;         ///< length of the still start when `pose` is not given; 0 = detect
  double min_rate_deg_s = 20.0; ///< samples with a slower relative rotation do not fit the axis
  /// The pose must be an upright stand (checked by the sensor-to-knee
  /// vectors). false: any still pose (a mechanism, a robot, a reference pose
  /// of one's choosing); zero is then that pose, and the "long axes" are
  /// gravity's direction in it (a failed check becomes a warning).
  bool require_upright = true;
  /// A calibration made before (e.g. on a functional calibration trial of
  /// the same session, the sensors not moved): used as it is, nothing is
  /// estimated. Its side must be `side`.
  std::optional<KneeCalibration> given;
};

/// What the calibration needs besides the trial.
struct KneeCalibrationInput {
  std::vector<Quat> q_S1S2;  ///< estimated relative orientation per sample
  Vec3 r1 = Vec3::Zero(), r2 = Vec3::Zero();          ///< joint-centre vectors [m]
  Vec3 acc_bias1 = Vec3::Zero(), acc_bias2 = Vec3::Zero();  ///< [m/s^2]
  Vec3 gyr_bias1 = Vec3::Zero(), gyr_bias2 = Vec3::Zero();  ///< [rad/s]
  /// Whether q_S1S2 in the pose is as good as anywhere (a smoother's). A
  /// causal filter's is its least certain (the start-up): the tibia frame
  /// then comes from the pose's gravity in S2 and the flexion axis's
  /// principal direction in S2 instead of being carried through the pose.
  bool pose_orientation_reliable = true;
  /// The estimate's 1-sigma about S1's axes per sample [rad] (a filter's;
  /// empty: none). Where the pose's orientation is not reliable and no later
  /// still period repeats the pose's posture, the pose's relative
  /// orientation is carried back by the gyros from the first sample after
  /// the pose where the estimate has settled (its largest sigma within
  /// twice its median after the pose).
  std::vector<Vec3> sigma_rel;
};


/// The functional calibration above (or options.given, its side checked).
/// Throws EstimationError when the pose is missing or is not an upright
/// stand (a sensor-to-knee vector more than 45° from its segment's long
/// axis), or when the knee barely moves.
KneeCalibration calibrateKnee(const ImuTrial& trial, const KneeCalibrationInput& in,
                              const KneeCalibrationOptions& options);

/// The options on their own (before any data is read): a given calibration
/// of the other knee, or with a pose or require_upright off, a pose that is
/// no START < END. Throws
/// InputError (Setting::Side / Setting::CalibPose).
void checkKneeCalibrationOptions(const KneeCalibrationOptions& options);

/// The samples [begin, end) of options.pose in the trial ({0, 0} without a
/// pose); throws InputError (Setting::CalibPose) when it holds fewer than 10.
/// Callers check it before estimating.
std::pair<std::size_t, std::size_t> poseSamples(const ImuTrial& trial,
                                                const KneeCalibrationOptions& options);

/// Anatomical angles [deg] of one relative orientation.
Vec3 kneeAnglesDeg(const Quat& q_S1S2, const KneeCalibration& c);

/// 1-sigma [deg] of the anatomical angles from the filter's per-axis 1-sigma
/// of q_S1S2 about S1's axes [rad] (treated as independent), through the
/// angles' Jacobian.
Vec3 kneeAngleSigmaDeg(const Quat& q_S1S2, const Vec3& sigma_rel_rad, const KneeCalibration& c);

/// The report's `anatomical` object (docs/conventions.md).
Json kneeCalibrationJson(const KneeCalibration& c);

/// A calibration from a report (`--report` of smooth/filter with
/// --anatomical) or from its `anatomical` object: side, q_S1F, q_S2T. Throws
/// InputError naming `source` when they are missing or not unit quaternions.
KneeCalibration kneeCalibrationFromJson(const Json& v, const std::string& source);


}  // namespace jointkin
