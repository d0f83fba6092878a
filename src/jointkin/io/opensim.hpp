// jointkin: OpenSim files (`--format opensim`).
//
// Motion (.mot, OpenSim Storage version 1): a name line, `version=1`,
// `nRows=N`, `nColumns=M` (time included), `inDegrees=yes`, `endheader`,
// then tab-separated `time` and one column per coordinate.
//
// Orientations (.sto for OpenSense's IMU placer and IMU inverse kinematics):
// `DataRate=R`, `DataType=Quaternion`, `version=3`, `OpenSimVersion=4.1`,
// `endheader`, then tab-separated `time` and one column per IMU named
// BODY_imu (e.g. `femur_r_imu`), each cell `w,x,y,z`.
// Layout as in OpenSim's documentation of OpenSense ("OpenSense - Workflow",
// the orientations file) and of Storage files; checked by tests with the
// reader below, not against OpenSim itself (not packaged in Debian).
#pragma once

#include <map>
#include <string>
#include <vector>

#include "jointkin/math/quaternion.hpp"
#include "jointkin/model/imu_trial.hpp"

namespace jointkin {

/// The .mot text: `columns[j][k]` is coordinate j at sample k [deg].
std::string formatOpenSimMotion(const std::string& name, const std::vector<double>& t,
                                const std::vector<std::string>& names,
                                const std::vector<std::vector<double>>& columns);

/// The orientations .sto text: `q[j][k]` is IMU j's orientation at sample k.
std::string formatOpenSenseOrientations(double rate_hz, const std::vector<double>& t,
                                        const std::vector<std::string>& names,
                                        const std::vector<std::vector<Quat>>& q);

/// OpenSense's two setup files for the orientations above (the `opensense
/// -C` IMUPlacer and `opensense -IK` IMUInverseKinematicsTool settings, as
/// opensim-core's IMUPlacer.h / IMUInverseKinematicsTool.h declare their
/// properties). Paths as given (OpenSim opens them from the working
/// directory, not the setup's).
struct OpenSenseSetup {
  std::string model_file = "Rajagopal_2015.osim";  ///< the model to calibrate
  std::string calibrated_model_file;  ///< IMUPlacer's output, IK's model
  /// The orientations IMUPlacer calibrates on: it takes the file's first
  /// row as the model's default pose (IMUPlacer.cpp: times[0]).
  std::string calibration_orientations;
  std::string orientations;  ///< the orientations IK tracks
  double t_begin = 0.0, t_end = 0.0;  ///< IK's time range [s]
  std::string output_motion_file;     ///< IK's .mot
};
/// The IMUPlacer setup: no heading correction (base_imu_label empty: the
/// orientations already face the model's +X at the calibration row) and
/// jointkin's z-up frame turned to OpenSim's y-up (sensor_to_opensim_rotations
/// -pi/2 0 0).
std::string formatImuPlacerSetup(const OpenSenseSetup& s);
/// The IMUInverseKinematicsTool setup (the same rotation).
std::string formatImuIkSetup(const OpenSenseSetup& s);

/// A Storage / TimeSeriesTable file as read back: the header's key=value
/// lines, the column labels (time first) and the cells as text.
struct OpenSimTable {
  std::map<std::string, std::string> header;
  std::string name;  ///< a header line without '=' (the .mot's first line)
  std::vector<std::string> labels;
  std::vector<std::vector<std::string>> rows;
  std::vector<long> row_lines;  ///< the file's line of each row (for messages)
  /// Column `label` as numbers; throws InputError naming the file and line.
  std::vector<double> numbers(const std::string& label) const;
  /// Column `label` as w,x,y,z quaternions.
  std::vector<Quat> quaternions(const std::string& label) const;
  std::string path;
};

/// Reads a .mot or .sto (tab-separated after `endheader`); throws InputError
/// naming file, line and column on a malformed file.
OpenSimTable readOpenSimTable(const std::string& path);

/// A constant rotation q_LG that levels the estimators' frame G (whose tilt
/// is free, docs/conventions.md): the mean specific force of both sensors
/// over the trial, mapped to G, points along +z of L (up). Heading unchanged
/// as far as possible (the smallest rotation).
Quat levellingRotation(const ImuTrial& trial, const std::vector<Quat>& q_GS1,
                       const std::vector<Quat>& q_GS2);
/// The same over any number of sensors: acc[i] and q_GS[i] are sensor i's
/// specific force (3 x n) and orientations in G.
Quat levellingRotation(const std::vector<const Eigen::Matrix3Xd*>& acc,
                       const std::vector<const std::vector<Quat>*>& q_GS);

/// The subject's heading for OpenSense: the turn about the vertical (z of
/// the levelled frame L) that points the femur's anterior axis along +x at
/// the knee calibration's pose, q_OL, and that pose's sample. OpenSense's
/// IMU placer takes the model's default pose, which faces +X, at its
/// calibration frame; jointkin's own heading (sensor 1's at the start) left
/// the femur 114 deg off +X on a simulated gait and knee_angle_r at 0
/// throughout (issue 39). `q_GS_femur`: the femur sensor's orientations in
/// G, `q_SF`: the femur's frame in that sensor (KneeCalibration::q_S1F),
/// the pose [pose_begin_s, pose_end_s] on a trial from t0 at rate_hz.
struct SubjectHeading {
  Quat q_OL = Quat::Identity();
  double turn_rad = 0.0;
  std::size_t k_pose = 0;
};
SubjectHeading subjectHeading(const Quat& q_LG, const std::vector<Quat>& q_GS_femur, const Quat& q_SF,
                              double pose_begin_s, double pose_end_s, double t0, double rate_hz);

/// The orientations file's column of a chain's sensor: BODY_imu, the names
/// of jointkin's limb mapped to the bodies of OpenSim's lower-limb models
/// (thigh* -> femur*, shank* -> tibia*, foot* -> calcn*: thigh_l ->
/// femur_l_imu), any other name kept (pelvis -> pelvis_imu).
std::string openSimImuName(const std::string& sensor);

}  // namespace jointkin
