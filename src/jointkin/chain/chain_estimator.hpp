// jointkin: joint angles over a chain or tree of N sensors, one per segment
// (pelvis - thigh - shank - foot; both legs from the pelvis), solved as one
// smoother: every sensor's orientation, one link per joint (the paper's
// eq. 4 between the joint's two sensors), so a middle segment is held from
// both sides and all joints share one heading.
//
// Steps: each joint is started as a two-sensor trial (startSmoother:
// preprocessing, its joint-centre fit, forward and backward filter); each
// link keeps its own fit's accelerometer biases; the starting
// orientations are composed down the tree from the root along the joints'
// relative orientations; then one runSmootherWindowed over the chain.
#pragma once

#include <string>
#include <vector>

#include "jointkin/estimation/pipeline.hpp"
#include "jointkin/model/chain_trial.hpp"

namespace jointkin {

struct ChainJointEstimate {
  std::string name;  ///< "parent-child"
  ChainLink link;
  JointCenterResult joint_center;  ///< the joint's own fit (the smoother's start)
  LinkCalibration calibration;     ///< final: r (parent as 1, child as 2) and the sensors' biases
  std::vector<Quat> q_rel;         ///< q_SparentSchild per sample
  double filter_mean_nis = 0.0;    ///< of the joint's start-up filter
};

struct ChainResult {
  std::vector<std::vector<Quat>> q_GS;  ///< per sensor, in the common frame G
  std::vector<ChainJointEstimate> joints;
  SmootherResult smoother;  ///< its summary (orientations moved to q_GS)
  std::vector<double> gyr_noise;  ///< per sensor [rad/s]
  std::vector<Vec3> gyr_bias;     ///< per sensor, from preprocessing [rad/s]
  StageTimes times;
};

struct ChainOptions {
  PipelineOptions pipeline;  ///< per-joint start and the smoother's options (r, biases estimated)
  double static_s = 0.0;     ///< still start [s]; 0 = detect it per joint
  /// What the chain smoother estimates with the orientations: "r" (every
  /// joint's r; the accelerometer biases held at each joint's fit), "b",
  /// "rb" or "none" (the fits' r and biases held). pipeline.smoother's own
  /// calibrate/fix_r/fix_bias are not used. On simulated gait "none" left
  /// the hip 0.8-6.5 deg off (the pelvis-thigh norm fit's r is 1-2 cm out),
  /// "r" 0.1-0.4 deg; "rb" traded the biases against the knee's tilt.
  std::string calibrate = "r";
  /// The chain is smoothed at every m-th sample (the smallest m that brings
  /// the rate to this or below; SmootherOptions::max_rate_hz), interpolated
  /// along the gyro [Hz]; 0 = pipeline.smoother.max_rate_hz. The per-sample
  /// block grows with N (12 unknowns for four sensors, 6 for two) and the
  /// banded factorisation with its cube: on 7-min simulated gait 50 Hz
  /// changed the joints by at most 0.012 deg against 100 Hz (3 seeds) and
  /// took 2.6 s instead of 4.5 s.
  double max_rate_hz = 50.0;
  /// Window length of long trials [s] (SmootherOptions::window_s; 0 =
  /// pipeline.smoother's). Half the two-sensor one: a window's problem holds
  /// four sensors (1 h of four sensors: 1.6 GB peak with 300 s, 2.1 GB with
  /// 600 s, 40 s and 38 s).
  double window_s = 300.0;
};

/// Throws InputError for options a chain does not take (given r or
/// biases: they are per joint) and EstimationError when a step fails.
ChainResult estimateChain(const ChainTrial& trial, const ChainSpec& spec,
                          const ChainOptions& options = {});

/// The report JSON of a chain run (docs/conventions.md "Chain report").
Json chainReport(const ChainTrial& trial, const ChainSpec& spec, const ChainOptions& options,
                 const ChainResult& result);

}  // namespace jointkin
