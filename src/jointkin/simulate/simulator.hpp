// jointkin: two-IMU simulator with ground truth (`jointkin simulate`).
//
// Physics (paper eq. 1 and 3, our sign for r in docs/conventions.md):
//   gyroscope      y_w = w_S + b_w(t) + e_w,    b_w a random walk from b_w(0)
//   accelerometer  y_a = R_SG (a_S - g_G) + b_a + e_a,   g_G = (0, 0, -9.81)
//   sensor position p_S = p_jc - R_GS r,  so  a_S = a_jc - R_GS ([dw x] + [w x]^2) r
// with r the vector from the sensor to the joint centre in the sensor frame.
#pragma once

#include <string>
#include <vector>

#include "jointkin/io/json_file.hpp"
#include "jointkin/math/quaternion.hpp"
#include "jointkin/model/chain_trial.hpp"
#include "jointkin/model/imu_trial.hpp"

namespace jointkin::sim {

inline constexpr double kGravity = 9.81;  ///< |g| used by the simulator [m/s^2]

/// Sensor error model. Noise values are per-sample standard deviations.
struct SensorGrade {
  double gyr_noise = 0.0;    ///< white gyro noise [rad/s]
  double acc_noise = 0.0;    ///< white accelerometer noise [m/s^2]
  double gyr_bias = 0.0;     ///< constant gyro bias per axis (random sign) [rad/s]
  double gyr_bias_rw = 0.0;  ///< gyro bias random walk [rad/s/sqrt(s)]
  double acc_bias = 0.0;     ///< accelerometer bias per axis (random sign) [m/s^2]
  /// With SimulationOptions::vary: the biases per axis are drawn uniformly
  /// from [-max, max] instead of +-gyr_bias, +-acc_bias.
  double gyr_bias_max = 0.0;  ///< [rad/s]
  double acc_bias_max = 0.0;  ///< [m/s^2]

  /// "ideal" (no errors), "good", "consumer"; throws InputError otherwise.
  static SensorGrade named(const std::string& name);
};

struct SimulationOptions {
  std::string motion = "gait";  ///< gait | jog | chair | cycling | robot | arbitrary
  double duration_s = 60.0;     ///< [s]
  double rate_hz = 100.0;       ///< [Hz]
  unsigned long long seed = 1;
  double static_s = 5.0;  ///< still start [s]
  double speed = 1.0;     ///< motion speed factor
  int dof = 0;            ///< joint DoF 1..3 (1 = hinge); 0 = the motion's default
  SensorGrade grade = SensorGrade::named("good");
  std::string grade_name = "good";
  double misalignment_deg = 3.0;  ///< angle of the reference-body misalignments [deg]
  /// Draw per seed: the motion's parameters (MotionParams::vary), the
  /// sensors' distances from the joint centre (|r| 5-30 cm), and the biases
  /// uniformly up to the grade's maxima. false: the fixed set-up of earlier
  /// versions (bundled samples, tests).
  bool vary = false;
  /// Sampled as recorders deliver it: each channel at a native rate of its
  /// own [Hz] (0: rate_hz) and its samples interpolated onto the trial's
  /// grid ("linear" or "hold"); each sensor's accelerometer behind its own
  /// gyro by acc_lag [s] (its sample stamped t is the specific force at
  /// t - lag); and every native sample's instant off its stamp by a white
  /// jitter of this std [s]. Two-sensor trials only.
  double acc_native_hz = 0.0, gyr_native_hz = 0.0;
  std::string interp = "linear";
  double acc_lag1_s = 0.0, acc_lag2_s = 0.0;
  double jitter_s = 0.0;
  /// A limb of both legs (simulateLimb): pelvis, thigh_l, shank_l, foot_l,
  /// thigh_r, shank_r, foot_r, a tree from the pelvis (gait and jog).
  bool both_legs = false;
  bool resampled() const {
    return acc_native_hz > 0.0 || gyr_native_hz > 0.0 || acc_lag1_s != 0.0 ||
           acc_lag2_s != 0.0 || jitter_s > 0.0;
  }
};

struct Simulation {
  SimulationOptions options;
  ImuTrial trial;                             ///< what the sensors measure
  std::vector<Quat> q_GS1, q_GS2;             ///< true sensor orientations in G
  std::vector<Quat> q_BR1, q_BR2;             ///< reference bodies in the base frame B
  Vec3 r1 = Vec3::Zero(), r2 = Vec3::Zero();  ///< sensor -> joint centre [m], sensor frames
  Quat q_S1R1, q_S2R2, q_BG;                  ///< constant misalignments of the reference
  Vec3 gyr_bias1_start, gyr_bias2_start;      ///< gyro bias at t = 0 [rad/s]
  Vec3 gyr_bias1_end, gyr_bias2_end;          ///< gyro bias at the end [rad/s]
  Vec3 acc_bias1, acc_bias2;                  ///< accelerometer biases [m/s^2]
  /// Anatomical truth (motion.hpp): the segment frames in the sensor frames
  /// (x anterior, y left, z up; the simulated leg is a left leg) and per
  /// sample the knee's flexion, adduction and internal rotation [deg] with a
  /// left knee's signs.
  Quat q_S1F, q_S2T;
  std::vector<Vec3> anatomical_deg;
  /// Gait: the heel strikes [s] (stride phase 0) and the stride amplitude at
  /// each (1 = walking; less during a pause's ramps and turning on the spot).
  std::vector<double> heel_strikes_s, heel_strike_amplitude;

  /// The true joint orientation q_S1S2 = q_GS1* q_GS2 at sample k.
  Quat q_S1S2(std::size_t k) const { return q_GS1[k].conjugate() * q_GS2[k]; }
  /// The sidecar JSON (docs/conventions.md).
  Json metadata() const;
};

Simulation simulate(const SimulationOptions& options);

/// A lower limb with one sensor per segment: pelvis (sacrum), thigh_l,
/// shank_l, foot_l (a left leg, as the two-segment simulation), joined at
/// the hip, knee and ankle (motion.hpp LimbState). The thigh and shank move
/// exactly as in the two-segment simulation of the same options.
struct LimbSimulation {
  SimulationOptions options;
  ChainTrial trial;                       ///< what the sensors measure
  ChainSpec spec;                         ///< pelvis-thigh_l, thigh_l-shank_l, shank_l-foot_l
  std::vector<std::vector<Quat>> q_GS;    ///< true sensor orientations, per sensor
  std::vector<Vec3> r_parent, r_child;    ///< per joint: sensor -> joint centre [m], sensor frames
  std::vector<Vec3> acc_bias;             ///< per sensor [m/s^2]
  std::vector<Vec3> gyr_bias_start, gyr_bias_end;  ///< per sensor [rad/s]
  /// The knee (thigh_l-shank_l): true anatomical angles per sample (flexion,
  /// adduction, rotation of the left knee) [deg] and the thigh's and shank's
  /// segment frames in their sensors, as Simulation's.
  std::vector<Vec3> knee_deg;
  Quat q_S1F = Quat::Identity(), q_S2T = Quat::Identity();
  /// With both legs, the right knee (thigh_r-shank_r) as the left's.
  std::vector<Vec3> knee_r_deg;
  Quat q_S1F_r = Quat::Identity(), q_S2T_r = Quat::Identity();
  /// The reference (PREFIX_ref.csv): one body per sensor, q_BRi = q_BG q_GSi
  /// q_SiRi, with constant misalignments of options.misalignment_deg.
  Quat q_BG = Quat::Identity();
  std::vector<Quat> q_SR;  ///< per sensor

  /// Joint j's true relative orientation q_SpSc at sample k.
  Quat relative(std::size_t j, std::size_t k) const {
    const ChainLink& l = spec.joints[j];
    return q_GS[l.parent][k].conjugate() * q_GS[l.child][k];
  }
  Json metadata() const;
};

/// The limb for options.motion (gait or jog); throws InputError otherwise.
/// With options.both_legs the right leg's three sensors follow the left
/// leg's four, which are as without it (their own random streams).
LimbSimulation simulateLimb(const SimulationOptions& options);

/// Writes PREFIX.csv (the chain CSV), PREFIX_ref.csv (t, then per sensor
/// NAME_q_w..z of its reference body), PREFIX_truth.csv (t, then per joint
/// PARENT-CHILD_q_w..z, then the knee's thigh_l-shank_l_flexion_deg,
/// _adduction_deg, _rotation_deg; both legs: the right knee's after them)
/// and PREFIX.json, each atomically; with both legs also PREFIX_tree.txt
/// (the tree's "parent child" lines, for --tree).
void writeLimbSimulation(const LimbSimulation& sim, const std::string& prefix);

/// Writes PREFIX.csv, PREFIX_ref.csv, PREFIX_truth.csv and PREFIX.json,
/// each atomically.
void writeSimulation(const Simulation& sim, const std::string& prefix);

}  // namespace jointkin::sim
