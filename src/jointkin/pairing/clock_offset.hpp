// jointkin: the constant clock offset between two per-sensor recordings.
//
// Criterion: the joint centre has one acceleration (paper eq. 4), so with the
// samples correctly matched the two sensors' joint-centre accelerations have
// equal norms (Seel et al. 2014):  | y_a1 + K1 r1 | = | y_a2 + K2 r2 |.
// A wrong offset pairs sensor 1 at t with sensor 2 at t + e, and no r makes
// the norms agree. For each candidate offset the joint centre is fitted
// (joint_center.hpp, on a subsample of a window of the recording, gyro biases
// of the still start removed) and the RMS residual scored; the estimate is the
// minimiser: a coarse grid over nominal +- the search range, then whole
// samples around the best, then quarter samples, then a parabola through the
// three lowest for the rest.
//
// (Cross-correlating the gyro or accelerometer norms, tried first, was biased
// by the lever-arm terms and ambiguous on periodic motion: 0.1-3 s wrong on
// simulated gait, robot and arbitrary motion.)
#pragma once

#include "jointkin/pairing/pair.hpp"

namespace jointkin {

struct ClockOffsetOptions {
  double search_s = 1.0;   ///< candidates: nominal +- this [s]
  double window_s = 60.0;  ///< recording used for the criterion, at most [s]
};

/// Estimates the offset to add to sensor 2's time stamps. `nominal_s`: the
/// centre of the search. The sharpness (best residual more than 0.1 s away /
/// residual at the estimate) says whether the minimum is distinct.
ClockOffsetCheck estimateClockOffset(const SingleImu& imu1, const SingleImu& imu2, double nominal_s,
                                     const ClockOffsetOptions& options = {});

/// Sensor 2's clock offset as time-stamp pairing chooses it (offset_mode
/// Auto or Estimate): the estimate, or clock_offset_s when the files share a
/// clock and the estimate is within 1.5 samples of it or not distinct (Auto;
/// a warning says which); EstimationError when it must be estimated and
/// cannot be. `check` is the estimate made.
struct ClockOffsetDecision {
  double offset_s = 0.0;  ///< to add to sensor 2's times
  ClockOffsetCheck check;
  std::vector<std::string> warnings;
};
ClockOffsetDecision decideClockOffset(const SingleImu& imu1, const SingleImu& imu2,
                                      const PairOptions& options);

/// Pairs the two recordings as `options` say (pair_by, offset_mode): by
/// packet counter, or by time stamps with the given or estimated offset.
PairResult pairRecordings(const SingleImu& imu1, const SingleImu& imu2, const PairOptions& options);

}  // namespace jointkin
