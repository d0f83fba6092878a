// jointkin: gait events and gait cycles from the shank sensor.
//
// Events (the shank sensor, sensor 2, of a thigh-shank pair):
//  - its sagittal angular velocity: the gyro projected on the gyro's
//    principal axis (in gait the shank turns mostly about its medio-lateral
//    axis), signed so that the largest excursions, the mid-swings, are
//    positive (cf. Aminian et al. 2002, J. Biomech. 35:689; Salarian et al.
//    2004, IEEE TBME 51:1434);
//  - mid-swings: peaks of that rate low-passed at 3 Hz, above 0.3 times its 98th
//    percentile and at least 0.6 stride periods apart (the period from the
//    autocorrelation); a 98th percentile under 1 rad/s is no gait (walking
//    swings the shank at 3-6 rad/s);
//  - heel strikes: after a mid-swing, within a stride and before the next
//    mid-swing (and not in the last 0.2 s of the trial), the largest transient of the
//    shank's specific force (its magnitude after removing a 10 Hz zero-phase
//    low-pass), the foot's impact. A stride whose largest transient is under
//    4 times the median transient level, or under 0.2 times the median
//    strike's, has no clear impact (a stride fading into a pause); when fewer
//    than 80 % of the strides have one, the cycles run from mid-swing to
//    mid-swing instead (`boundary` says which).
// Cycles: consecutive boundaries 0.6-1.5 median strides apart (longer gaps
// are pauses), each resampled to 0-100 % (101 points).
#pragma once

#include <string>
#include <vector>

#include "jointkin/io/json_file.hpp"
#include "jointkin/math/quaternion.hpp"
#include "jointkin/model/imu_trial.hpp"

namespace jointkin {

struct GaitOptions {
  double min_stride_s = 0.5, max_stride_s = 3.0;  ///< search range of the stride period [s]
  int points = 101;                               ///< samples per normalised cycle
};

struct GaitEvents {
  Vec3 axis_S2 = Vec3::UnitY();  ///< the shank's sagittal rotation axis in S2 (mid-swing positive)
  double stride_period_s = 0;    ///< from the autocorrelation
  std::vector<std::size_t> mid_swings, heel_strikes;  ///< sample indices
  std::string boundary;          ///< "heel strike" or "mid-swing"
  double impact_fraction = 0;    ///< strides with a clear impact
};

/// Throws EstimationError when fewer than 3 strides are found.
GaitEvents detectGaitEvents(const ImuTrial& trial, const GaitOptions& options = {});

struct GaitCycles {
  GaitEvents events;
  /// Cycle i runs from sample begin[i] to end[i] (boundaries of `events`).
  std::vector<std::size_t> begin, end;
  double stride_mean_s = 0, stride_sd_s = 0;
  double cadence_steps_min = 0;  ///< 2 steps per stride (both legs assumed alike)
  std::vector<Vec3> mean_deg, sd_deg;  ///< per normalised point (flexion, adduction, rotation)
  /// Per cycle (mean and SD over cycles): range of motion, maximum (swing
  /// peak) and minimum flexion, and the stance peak (largest flexion in the
  /// first 40 % after a heel strike; NaN for mid-swing boundaries).
  Vec3 rom_mean_deg = Vec3::Zero(), rom_sd_deg = Vec3::Zero();
  double flexion_max_mean_deg = 0, flexion_max_sd_deg = 0;
  double flexion_min_mean_deg = 0, flexion_min_sd_deg = 0;
  double stance_peak_mean_deg = 0, stance_peak_sd_deg = 0;
};

/// The cycles of `angles_deg` (one row per trial sample: flexion,
/// adduction, rotation) between the events. Throws EstimationError when
/// fewer than 3 cycles are found.
GaitCycles gaitCycles(const ImuTrial& trial, const std::vector<Vec3>& angles_deg,
                      const GaitOptions& options = {});

/// The JSON of `jointkin cycles --gait` (docs/conventions.md).
Json gaitCyclesJson(const GaitCycles& c, const std::vector<double>& t);

/// The report's `gait` object (`--gait`): gaitCyclesJson, or {"error": why}
/// when no cycles are found (the angles stand; *warning gets the message).
Json gaitReport(const ImuTrial& trial, const std::vector<Vec3>& angles_deg, std::string* warning);

}  // namespace jointkin
