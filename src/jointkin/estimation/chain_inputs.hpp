// jointkin: the smoother's inputs for a chain (or tree) of N sensors joined
// by J joints, one sensor per segment. Two sensors and one joint are the
// special case: chainFromLink() turns the two-sensor LinkInputs into it.
//
// Per sensor i: the measured specific force y_i, K_i = [w x]^2 + [dw x] and
// the gyro steps phi_i (link_model.hpp). Per joint j between a parent p and
// a child c: the joint centre's specific force seen from each,
//   a_jc,p = y_p - b_p + K_p r_p,j     a_jc,c = y_c - b_c + K_c r_c,j   (paper eq. 5)
// with r the vectors from the two sensors to THIS joint's centre (a middle
// segment's sensor has one per joint it takes part in) and b the
// accelerometer bias block the joint uses for that sensor (ChainJoint::
// bias_parent/bias_child: one per sensor shared by its joints, or one per
// joint and side).
#pragma once

#include <optional>
#include <vector>

#include "jointkin/estimation/link_model.hpp"

namespace jointkin {

/// What the smoother reads of one sensor, per sample, in its own frame.
struct SensorSteps {
  Eigen::Matrix3Xd y;     ///< measured specific force [m/s^2]
  std::vector<Mat3> K;    ///< [w x]^2 + [dw x] (empty: the calibration cannot be estimated)
  std::vector<Vec3> phi;  ///< step rotation of t-1 -> t (phi[0] = 0) [rad]
  std::vector<Quat> dq;   ///< exp(phi) (dq[0] = identity)
  /// The error estimate of K's dw (LinkInputs::dw_err1) [rad/s^2]; empty = none.
  Eigen::Matrix3Xd dw_err;
  /// The 1-sigma of the gyro bias removed from the rates (LinkInputs::
  /// gyr_bias_sigma1) [rad/s]; 0 = not known.
  double gyr_bias_sigma = 0.0;
  /// d y / dt at each sample [m/s^3] at the full rate (accelerometerRateInBand);
  /// empty: formed from y where needed (accelerometerRate).
  Eigen::Matrix3Xd y_rate;
};

/// The central difference of the specific force at every sample, one-sided
/// at the ends [m/s^3]: what the lag's first-order term reads (LaggedLinkCost)
/// when SensorSteps::y_rate is not given. Its white noise (the
/// accelerometer's, sqrt(2) / (2 dt) times it) is an error in the lag's
/// regressor that draws the lag towards zero: accelerometerRateInBand.
inline Eigen::Matrix3Xd accelerometerRate(const Eigen::Matrix3Xd& y, double dt) {
  const Eigen::Index n = y.cols();
  Eigen::Matrix3Xd d = Eigen::Matrix3Xd::Zero(3, n);
  if (n < 2) return d;
  for (Eigen::Index k = 1; k + 1 < n; ++k) d.col(k) = (y.col(k + 1) - y.col(k - 1)) / (2.0 * dt);
  d.col(0) = (y.col(1) - y.col(0)) / dt;
  d.col(n - 1) = (y.col(n - 1) - y.col(n - 2)) / dt;
  return d;
}

/// One joint: the link between a parent and a child sensor.
struct ChainJoint {
  std::size_t parent = 0, child = 1;   ///< sensor indices
  Eigen::Matrix3Xd a_parent, a_child;  ///< a_jc at the chain's calibration [m/s^2]
  /// This joint's own part of its sensors' accelerometer biases, added to
  /// the sensors' shared ones (ChainCalibration::acc_bias): a chain holds
  /// each joint's fit here, so every link starts as its two-sensor fit and
  /// the shared blocks, when estimated, are corrections with a zero-mean
  /// prior. Zero for two sensors [m/s^2].
  Vec3 acc_offset_parent = Vec3::Zero(), acc_offset_child = Vec3::Zero();
  /// Near-hinge motion: the unobservable direction of (r_parent, r_child)
  /// (unit, 6-vector), held at its start value by a strong prior.
  std::optional<Eigen::Matrix<double, 6, 1>> hinge_direction;
  /// The indices of the bias blocks (ChainCalibration::acc_bias) of this
  /// joint's parent and child: the sensor indices when the sensors' biases
  /// are shared by their joints, 2j and 2j + 1 when every joint has its own.
  std::size_t bias_parent = 0, bias_child = 1;
};

/// The calibration of all links, stacked [r_p,0; r_c,0; r_p,1; r_c,1; ...;
/// b_0; b_1; ...] (6J + 3B, B bias blocks): for two sensors [r1; r2; b1;
/// b2], the LinkCalibration's order.
struct ChainCalibration {
  std::vector<Vec3> r_parent, r_child;  ///< per joint, sensor frames [m]
  /// Per bias block (ChainJoint::bias_parent/bias_child) [m/s^2].
  std::vector<Vec3> acc_bias;

  std::size_t joints() const { return r_parent.size(); }
  std::size_t biasBlocks() const { return acc_bias.size(); }
  std::size_t dim() const { return 6 * joints() + 3 * biasBlocks(); }
  Eigen::VectorXd stacked() const {
    Eigen::VectorXd c(static_cast<Eigen::Index>(dim()));
    const auto J = static_cast<Eigen::Index>(joints());
    for (Eigen::Index j = 0; j < J; ++j) {
      c.segment<3>(6 * j) = r_parent[static_cast<std::size_t>(j)];
      c.segment<3>(6 * j + 3) = r_child[static_cast<std::size_t>(j)];
    }
    for (std::size_t i = 0; i < biasBlocks(); ++i) {
      c.segment<3>(6 * J + 3 * static_cast<Eigen::Index>(i)) = acc_bias[i];
    }
    return c;
  }
  /// The inverse of stacked() for this calibration's numbers of joints and sensors.
  void setStacked(const double* c) {
    const std::size_t J = joints();
    for (std::size_t j = 0; j < J; ++j) {
      r_parent[j] = Vec3(c[6 * j], c[6 * j + 1], c[6 * j + 2]);
      r_child[j] = Vec3(c[6 * j + 3], c[6 * j + 4], c[6 * j + 5]);
    }
    for (std::size_t i = 0; i < biasBlocks(); ++i) {
      const double* b = c + 6 * J + 3 * i;
      acc_bias[i] = Vec3(b[0], b[1], b[2]);
    }
  }
};

struct ChainInputs {
  double dt = 0.0;  ///< [s]
  /// Time from the trial's first sample (where the gyro bias was taken) to
  /// this one's first: a window's offset [s].
  double elapsed_s = 0.0;
  std::vector<SensorSteps> sensors;
  std::vector<ChainJoint> joints;
  ChainCalibration calibration;  ///< what the joints' a_jc were formed with
  std::size_t size() const { return sensors.empty() ? 0 : static_cast<std::size_t>(sensors[0].y.cols()); }

  /// Forms every joint's a_jc anew for another calibration.
  void recalibrate(const ChainCalibration& c) {
    calibration = c;
    for (std::size_t j = 0; j < joints.size(); ++j) {
      ChainJoint& jt = joints[j];
      const SensorSteps &p = sensors[jt.parent], &ch = sensors[jt.child];
      const auto n = p.y.cols();
      jt.a_parent.resize(3, n);
      jt.a_child.resize(3, n);
      for (Eigen::Index k = 0; k < n; ++k) {
        const auto i = static_cast<std::size_t>(k);
        jt.a_parent.col(k) =
            p.y.col(k) - c.acc_bias[jt.bias_parent] - jt.acc_offset_parent + p.K[i] * c.r_parent[j];
        jt.a_child.col(k) =
            ch.y.col(k) - c.acc_bias[jt.bias_child] - jt.acc_offset_child + ch.K[i] * c.r_child[j];
      }
    }
  }
};

/// Sensor 1 (`first`) or sensor 2 of the two-sensor inputs as a chain's
/// sensor steps, moved out of `in` (only that sensor's members are taken, so
/// the other can be taken after it).
inline SensorSteps sensorStepsFromLink(LinkInputs&& in, bool first) {
  if (first) {
    return {std::move(in.y1), std::move(in.K1), std::move(in.phi1), std::move(in.dq1),
            std::move(in.dw_err1), in.gyr_bias_sigma1, Eigen::Matrix3Xd()};
  }
  return {std::move(in.y2), std::move(in.K2), std::move(in.phi2), std::move(in.dq2),
          std::move(in.dw_err2), in.gyr_bias_sigma2, Eigen::Matrix3Xd()};
}

/// The inverse of sensorStepsFromLink: the steps moved back into sensor 1
/// (`first`) or sensor 2 of the two-sensor inputs.
inline void sensorStepsToLink(SensorSteps&& s, LinkInputs& in, bool first) {
  (first ? in.y1 : in.y2) = std::move(s.y);
  (first ? in.K1 : in.K2) = std::move(s.K);
  (first ? in.phi1 : in.phi2) = std::move(s.phi);
  (first ? in.dq1 : in.dq2) = std::move(s.dq);
  (first ? in.dw_err1 : in.dw_err2) = std::move(s.dw_err);
}

/// The two-sensor inputs as a chain: sensor 1 the parent, sensor 2 the
/// child, one joint. The matrices are moved, not copied.
inline ChainInputs chainFromLink(LinkInputs&& in) {
  ChainInputs ch;
  ch.dt = in.dt;
  ch.sensors.resize(2);
  ch.sensors[0] = sensorStepsFromLink(std::move(in), true);
  ch.sensors[1] = sensorStepsFromLink(std::move(in), false);
  ChainJoint j;
  j.a_parent = std::move(in.a1);
  j.a_child = std::move(in.a2);
  ch.joints.push_back(std::move(j));
  ch.calibration.r_parent = {in.calibration.r1};
  ch.calibration.r_child = {in.calibration.r2};
  ch.calibration.acc_bias = {in.calibration.b1, in.calibration.b2};
  return ch;
}

/// Joint j's calibration in the two-sensor form (its parent as sensor 1;
/// the biases with the joint's own parts).
inline LinkCalibration jointCalibration(const ChainCalibration& c, std::size_t j,
                                        const ChainJoint& joint) {
  LinkCalibration k;
  k.r1 = c.r_parent[j];
  k.r2 = c.r_child[j];
  k.b1 = c.acc_bias[joint.bias_parent] + joint.acc_offset_parent;
  k.b2 = c.acc_bias[joint.bias_child] + joint.acc_offset_child;
  return k;
}

/// Samples [begin, end) of the chain inputs.
ChainInputs sliceChainInputs(const ChainInputs& in, std::size_t begin, std::size_t end);

/// Every m-th sample of the chain inputs with the m gyro steps between
/// composed (a smoother at a reduced rate).
ChainInputs decimateChainInputs(const ChainInputs& in, std::size_t m);

}  // namespace jointkin
