// jointkin: motions of two rigid segments joined at a joint centre, for the
// simulator. Each motion gives, at any time, both segments' orientations with
// exact body rates and accelerations, and the joint centre's acceleration.
//
// Segment frames: z along the segment; segment 1 lies above the joint centre
// (+z), segment 2 below it (-z); x forward, y left (gait).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "jointkin/simulate/rotation_chain.hpp"

namespace jointkin::sim {

struct MotionState {
  ChainKinematics seg1;        ///< R_G_seg1, body rate and acceleration of segment 1
  ChainKinematics seg2;        ///< the same for segment 2
  Vec3 a_jc_G = Vec3::Zero();  ///< joint-centre acceleration in G [m/s^2] (gravity excluded)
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

class Motion {
 public:
  virtual ~Motion() = default;
  virtual MotionState at(double t) const = 0;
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
