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

#include <limits>

#include "jointkin/pairing/pair.hpp"

namespace jointkin {

struct ClockOffsetOptions {
  double search_s = 1.0;   ///< candidates: nominal +- this [s]
  double window_s = 60.0;  ///< recording used for the criterion, at most [s]
  bool at_end = false;     ///< the window at the end of the overlap instead of its start
  /// When finite: the window centred here (sensor 1's clock) instead
  /// (clipped to where sensor 2 has data for every candidate).
  double center_s = std::numeric_limits<double>::quiet_NaN();
};

/// Clock drift (PairOptions::clock_drift): the offset is estimated again in
/// the last window of the overlap, searched within kMaxClockDrift x the
/// windows' distance (and 3 samples) of the first estimate; when both are
/// distinct and differ by more than kClockDriftMinSamples samples, sensor
/// 2's times are corrected by the line through the two, the offset is
/// estimated again in windows spread over the overlap (one per window length,
/// at least 3, at most kClockDriftWindows; each within 3 samples) and the
/// least-squares line through those refines the correction (offset and rate).
/// Needs an overlap of at least kClockDriftMinOverlapS. (Measured on a simulated 7-minute gait at 100 Hz,
/// sensor 2's clock 10 / 20 / 50 ppm fast: the smoother's error 0.83 / 1.5
/// deg against 0.05-0.11 with one clock, and no convergence at 50 ppm,
/// docs/formats.md.)
inline constexpr double kMaxClockDrift = 1e-3;
inline constexpr double kClockDriftMinSamples = 0.2;
inline constexpr double kClockDriftMinOverlapS = 150.0;
inline constexpr int kClockDriftWindows = 8;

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
  double offset_s = 0.0;  ///< to add to sensor 2's times (at drift.origin_s)
  ClockOffsetCheck check;
  ClockDrift drift;  ///< rate 0 unless found and applied
  std::vector<std::string> warnings;
};
ClockOffsetDecision decideClockOffset(const SingleImu& imu1, const SingleImu& imu2,
                                      const PairOptions& options);

/// Inside a catch of an EstimationError from estimating `trial`: rethrows it,
/// for a smoother that did not converge with a hint added when the trial's
/// two sensors drift apart in time (the offset between them estimated at its
/// start and at its end, as the pairing does, more than half a sample
/// apart): a trial CSV whose sensors were not sampled on one clock.
[[noreturn]] void rethrowWithClockDriftHint(const ImuTrial& trial);
/// The hint itself, or "" when the trial is shorter than
/// kClockDriftMinOverlapS or its sensors do not drift apart.
std::string clockDriftHint(const ImuTrial& trial);

/// Pairs the two recordings as `options` say (pair_by, offset_mode): by
/// packet counter, or by time stamps with the given or estimated offset.
PairResult pairRecordings(const SingleImu& imu1, const SingleImu& imu2, const PairOptions& options);

}  // namespace jointkin
