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

/// The orientations file's column of a chain's sensor: BODY_imu, the names
/// of jointkin's limb mapped to the bodies of OpenSim's lower-limb models
/// (thigh* -> femur*, shank* -> tibia*, foot* -> calcn*: thigh_l ->
/// femur_l_imu), any other name kept (pelvis -> pelvis_imu).
std::string openSimImuName(const std::string& sensor);

}  // namespace jointkin
