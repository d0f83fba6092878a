// jointkin: the checks every estimation runs on a trial before it starts
// (`jointkin info` prints them: io/trial_summary.hpp).
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "jointkin/model/imu_trial.hpp"
#include "jointkin/model/preprocess.hpp"

namespace jointkin {

struct TrialCheck {
  std::vector<StillPeriod> still_periods;  ///< both sensors still
  std::optional<StillStats> initial;       ///< initial still period, if any
  std::vector<std::string> warnings;       ///< unit and set-up warnings
};

/// Finds still periods, the initial still period (the first `static_seconds`
/// when > 0) and collects warnings (units, no initial still period, resampling).
TrialCheck checkTrial(const ImuTrial& trial, double static_seconds = 0.0,
                      const TrialReadInfo& read_info = {}, const StillOptions& opt = {});

/// Warnings about the sensors' signals: a channel constant over the whole
/// trial (dead), saturation (an extreme value held in runs of >= 3 samples,
/// at least twice, far from the signal's median), isolated one-sample spikes,
/// and a sampling rate below 20 Hz.
std::vector<std::string> sensorWarnings(const ImuTrial& trial);

}  // namespace jointkin
