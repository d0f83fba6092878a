// jointkin: writing trials as CSV (the wide trial CSV of docs/conventions.md,
// and one sensor as a generic per-sensor CSV).
#pragma once

#include <string>

#include "jointkin/model/chain_trial.hpp"
#include "jointkin/model/imu_trial.hpp"

namespace jointkin {

/// The trial as the canonical wide CSV (header, then one row per sample).
std::string formatTrialCsv(const ImuTrial& trial);
/// Sensor 1 or 2 of a trial as a generic per-sensor CSV (t, acc_x, ..., gyr_z),
/// with `time_offset_s` added to the times (a clock of its own).
std::string formatImuCsv(const ImuTrial& trial, int sensor, double time_offset_s = 0.0);

/// A chain trial as the wide chain CSV: t, then acc_NAME_x .. gyr_NAME_z
/// for each sensor in order.
std::string formatChainCsv(const ChainTrial& trial);

}  // namespace jointkin
