// jointkin: motions of two rigid segments joined at a joint centre, for the
// simulator. Each motion gives, at any time, both segments' orientations with
// exact body rates and accelerations, and the joint centre's acceleration.
//
// Segment frames: z along the segment; segment 1 lies above the joint centre
// (+z), segment 2 below it (-z); x forward, y left (gait). The sensors sit on
// the +y side, so the simulated leg is a LEFT leg with its sensors lateral.
// The knee's rotations Ry(flexion) Rx(var) Rz(rot) from segment 1 to 2 are
// the joint coordinate system of Grood & Suntay (docs/conventions.md): all
// angles are 0 in the still start's upright stand (gait), and for a left leg
// adduction = -var, internal rotation = -rot.
#pragma once

#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "jointkin/simulate/rotation_chain.hpp"

namespace jointkin::sim {

struct MotionState {
  ChainKinematics seg1;        ///< R_G_seg1, body rate and acceleration of segment 1
  ChainKinematics seg2;        ///< the same for segment 2
  Vec3 a_jc_G = Vec3::Zero();  ///< joint-centre acceleration in G [m/s^2] (gravity excluded)
  /// Gait only: strides since the start (a heel strike of this leg at every
  /// integer) and the stride amplitude (1 = walking, 0 = standing); NaN and 0
  /// for the other motions.
  double gait_cycles = std::numeric_limits<double>::quiet_NaN();
  double gait_amplitude = 0.0;
};

struct MotionParams {
  double duration_s = 60.0;  ///< total length [s]
  double static_s = 5.0;     ///< still start [s]
  double speed = 1.0;        ///< speed factor (robot; gait scales cadence)
  int dof = 0;               ///< joint degrees of freedom 1..3; 0 = the motion's natural one
  unsigned long long seed = 1;
  /// Draw the motion's parameters per seed (gait: stride frequency 0.7-1.1 Hz,
  /// speed, pauses 5-20 s, knee ab/adduction and rotation 2-10 deg, heel-strike
  /// impacts; the other motions likewise), for validation that no single set
  /// of parameters can be tuned to. false: the fixed parameters of earlier
  /// versions (the bundled sample and the tests).
  bool vary = false;
};

/// A lower limb of four segments, pelvis - thigh - shank - foot, joined at
/// the hip, knee and ankle (jointkin simulate MOTION --limb). Per segment
/// its kinematics and the acceleration in G of its origin: the pelvis's and
/// the thigh's is the hip centre, the shank's the knee centre (the two-
/// segment MotionState's joint centre), the foot's the ankle centre. The
/// thigh and shank are the two-segment motion's seg1 and seg2 exactly.
struct LimbState {
  static constexpr int kSegments = 4;
  ChainKinematics seg[kSegments];
  Vec3 a_origin_G[kSegments];
  /// The right leg's thigh, shank and foot and the accelerations of their
  /// origins (the right hip, knee and ankle centres), where the motion has
  /// one (Motion::hasRightLeg).
  bool has_right = false;
  ChainKinematics right[3];
  Vec3 a_right_origin_G[3];
};

class Motion {
 public:
  virtual ~Motion() = default;
  virtual MotionState at(double t) const = 0;
  /// Whether limbAt() is available for this motion.
  virtual bool hasLimb() const { return false; }
  /// The four-segment limb at time t (hasLimb() motions only).
  virtual LimbState limbAt(double t) const;
  /// Throws InputError (naming the motions that have one) unless hasLimb().
  void requireLimb() const;
  /// Whether limbAt() fills the right leg too (LimbState::right).
  virtual bool hasRightLeg() const { return false; }
  /// The right hip centre in the pelvis's frame, from its origin (the left
  /// hip) [m]: hip centres about 18 cm apart.
  Vec3 right_hip_in_pelvis{0.0, -0.18, 0.0};
  /// Nominal sensor positions of the limb's segments relative to their
  /// origins, in the segment frames [m]: sacrum (on the midline, behind and
  /// above the left hip), lateral thigh, latero-cranial shank, foot dorsum.
  Vec3 limb_sensor_from_origin[LimbState::kSegments] = {
      {-0.12, -0.09, 0.08}, {0.0, 0.075, -0.24}, {0.02, 0.055, -0.14}, {0.08, 0.0, -0.04}};
  /// Each segment's distal joint in its frame, relative to its origin
  /// (pelvis: the hip is its origin; foot: none) [m].
  Vec3 limb_distal_joint[LimbState::kSegments] = {
      {0.0, 0.0, 0.0}, {0.0, 0.0, -0.44}, {0.0, 0.0, -0.42}, {0.0, 0.0, 0.0}};
  virtual std::string name() const = 0;
  /// Nominal sensor positions relative to the joint centre, in the segment
  /// frames [m]; the simulator perturbs them per seed.
  Vec3 sensor1_from_jc_seg1{0.0, 0.07, 0.20};
  Vec3 sensor2_from_jc_seg2{0.0, 0.06, -0.16};
};

/// "gait", "jog", "chair", "cycling", "robot" or "arbitrary"; throws
/// InputError for other names.
std::unique_ptr<Motion> makeMotion(const std::string& name, const MotionParams& params);

/// The motion names makeMotion accepts.
const std::vector<std::string>& motionNames();

}  // namespace jointkin::sim
