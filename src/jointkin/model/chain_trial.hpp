// jointkin: N IMUs on a chain or tree of segments (one sensor per segment),
// sampled together, and the joints between them.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "jointkin/model/imu_trial.hpp"

namespace jointkin {

/// N named sensors sampled together at a uniform rate; column k of each
/// 3xN matrix is sample k in that sensor's own frame.
struct ChainTrial {
  std::string source;                 ///< file name, for messages
  std::vector<std::string> names;     ///< sensor names (the CSV's acc_<name>_x ...)
  std::vector<double> t;              ///< time [s], strictly increasing, uniform
  std::vector<Eigen::Matrix3Xd> acc;  ///< per sensor: specific force [m/s^2]
  std::vector<Eigen::Matrix3Xd> gyr;  ///< per sensor: angular rate [rad/s]
  double rate_hz = 0.0;

  std::size_t size() const { return t.size(); }
  std::size_t sensors() const { return names.size(); }
  double dt() const { return 1.0 / rate_hz; }
  double duration() const { return t.empty() ? 0.0 : t.back() - t.front(); }  ///< as ImuTrial's

  /// Sensors a (as sensor 1) and b (as sensor 2) as a two-IMU trial.
  ImuTrial pair(std::size_t a, std::size_t b) const {
    ImuTrial p;
    p.source = source + " [" + names[a] + "-" + names[b] + "]";
    p.t = t;
    p.rate_hz = rate_hz;
    p.acc1 = acc[a];
    p.gyr1 = gyr[a];
    p.acc2 = acc[b];
    p.gyr2 = gyr[b];
    return p;
  }
  /// The same by the sensors' names; throws InputError naming the trial
  /// for a name it does not have.
  ImuTrial pairNamed(const std::string& a, const std::string& b) const;
};

/// Why `name` cannot name a sensor, or "" when it can. Sensor names become
/// parts of file names (PREFIX_PARENT-CHILD.csv) and CSV headers: no '/',
/// '\\', "..", control characters (a newline), spaces, ',' or '=', and not
/// empty.
std::string sensorNameProblem(const std::string& name);

/// The trial with only the sensors `keep` (names, in the trial's order);
/// throws InputError naming `what` for a name the trial does not have.
ChainTrial selectSensors(const ChainTrial& trial, const std::vector<std::string>& keep,
                         const std::string& what);

/// One joint: the parent (proximal) and the child (distal) sensor.
struct ChainLink {
  std::size_t parent = 0, child = 1;
};

/// The joints of a chain or tree over a trial's sensors, ordered so that
/// every parent is the root or the child of an earlier joint.
struct ChainSpec {
  std::vector<ChainLink> joints;
  std::size_t root = 0;
  /// "parent-child", the joint's name in files and reports.
  static std::string jointName(const std::vector<std::string>& names, const ChainLink& j) {
    return names[j.parent] + "-" + names[j.child];
  }
  /// Every joint's name, ", " between them (for messages).
  std::string jointList(const std::vector<std::string>& names) const {
    std::string out;
    for (const ChainLink& l : joints) out += (out.empty() ? "" : ", ") + jointName(names, l);
    return out;
  }
};

/// A chain in the order given: "pelvis,thigh_r,shank_r,foot_r" joins each
/// name to the next; every sensor of `names` must be in it (selectSensors
/// first for a part of a trial). Throws InputError (unknown or repeated
/// name, fewer than two, a sensor left out) naming `what` (the option or
/// file the text came from).
ChainSpec parseChain(const std::string& text, const std::vector<std::string>& names,
                     const std::string& what);

/// The same from the names one by one.
ChainSpec chainFromNames(const std::vector<std::string>& order, const std::vector<std::string>& names,
                         const std::string& what);

/// The chain of `order` (sensor names from the root down; empty = the
/// trial's own order). Naming fewer sensors than the trial has (at least
/// two) leaves the others out of `trial`.
ChainSpec chainOf(ChainTrial& trial, std::vector<std::string> order, const std::string& what);

/// A tree from (parent, child) sensor names, checked as orderTree checks it.
ChainSpec treeOf(const std::vector<std::pair<std::string, std::string>>& links,
                 const std::vector<std::string>& names, const std::string& what);

/// A tree from "parent child" lines ('#' comments, blank lines skipped):
/// one root, every other sensor the child of exactly one joint, no cycles,
/// every sensor of the trial in it. Throws InputError naming path and line.
ChainSpec readTreeFile(const std::string& path, const std::vector<std::string>& names);

/// The joints of `links` reordered parents first, checked to be one tree
/// over all `n` sensors; throws InputError naming `what` otherwise.
ChainSpec orderTree(std::vector<ChainLink> links, std::size_t n,
                    const std::vector<std::string>& names, const std::string& what);

}  // namespace jointkin
