// jointkin: the checks every estimation runs on a trial before it starts
// (`jointkin info` prints them: io/trial_summary.hpp).
#pragma once

#include <array>
#include <optional>
#include <string>
#include <vector>

#include "jointkin/model/imu_trial.hpp"
#include "jointkin/model/preprocess.hpp"

namespace jointkin {

/// One channel's isolated one-sample spikes (sensorWarnings): block 0-3 =
/// acc1, gyr1, acc2, gyr2, axis 0-2, the samples.
struct ChannelSpikes {
  int block = 0, axis = 0;
  std::vector<std::size_t> samples;
};

struct TrialCheck {
  std::vector<StillPeriod> still_periods;  ///< both sensors still
  std::optional<StillStats> initial;       ///< initial still period, if any
  std::vector<std::string> warnings;       ///< unit and set-up warnings
  /// Fraction of the samples where some axis is saturated: acc1, gyr1,
  /// acc2, gyr2 (sensorWarnings).
  std::array<double, 4> saturated{};
  std::vector<ChannelSpikes> spikes;  ///< isolated spikes, per channel that has any
};

/// Saturation that the estimate cannot survive, measured on a 60-s gait
/// (simulate gait --seed 2) clipped at a range: sensor 2's gyro saturated on
/// 0.35 / 4.6 / 7.2 / 12 % of the samples gave 0.16 / 0.37 / 1.5 / 18 deg RMS
/// (unclipped 0.039); its accelerometer on 8.4 / 13 / 28 % gave 0.08 / 0.17 /
/// 1.9 deg. Above these fractions the estimate fails (EstimationError).
inline constexpr double kMaxGyroSaturated = 0.02;
inline constexpr double kMaxAccSaturated = 0.10;
/// Throws EstimationError when a sensor saturates on more than those fractions.
void checkSaturation(const TrialCheck& check);

/// Finds still periods, the initial still period (the first `static_seconds`
/// when > 0) and collects warnings (units, no initial still period, resampling).
TrialCheck checkTrial(const ImuTrial& trial, double static_seconds = 0.0,
                      const TrialReadInfo& read_info = {}, const StillOptions& opt = {});

/// Warnings about the sensors' signals: a channel constant over the whole
/// trial (dead), saturation (an extreme value held in runs of >= 3 samples,
/// at least twice, far from the signal's median), isolated one-sample spikes,
/// and a sampling rate below 20 Hz.
/// `saturated` (if given): per block (acc1, gyr1, acc2, gyr2) the fraction
/// of samples where some axis is saturated.
/// `spikes` (if given): the isolated spikes found, per channel.
std::vector<std::string> sensorWarnings(const ImuTrial& trial,
                                        std::array<double, 4>* saturated = nullptr,
                                        std::vector<ChannelSpikes>* spikes = nullptr);

/// c's spikes in `channel` (its block's matrix) replaced by their
/// neighbours' mean.
void repairSpikes(const ChannelSpikes& c, Eigen::Matrix3Xd& channel);

/// The trial with the isolated one-sample spikes the check found (a sample
/// leaving both neighbours, which agree, by more than 30 times the channel's
/// robust step and 200 m/s^2 / 20 rad/s) replaced by the mean of their
/// neighbours; nullopt when there is none. A single 400 m/s^2 sample moved
/// the joint-centre fit's r1 by 0.66 m (155 deg RMS error) before.
std::optional<ImuTrial> withoutSpikes(const ImuTrial& trial, const TrialCheck& check);

}  // namespace jointkin
