// jointkin: writing trials as CSV (the wide trial CSV of docs/conventions.md,
// and one sensor as a generic per-sensor CSV).
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "jointkin/model/chain_trial.hpp"
#include "jointkin/model/imu_trial.hpp"

namespace jointkin {

/// The trial as the canonical wide CSV (header, then one row per sample).
std::string formatTrialCsv(const ImuTrial& trial);
/// Sensor 1 or 2 of a trial as a generic per-sensor CSV (t, acc_x, ..., gyr_z),
/// with `time_offset_s` added to the times (a clock of its own).
std::string formatImuCsv(const ImuTrial& trial, int sensor, double time_offset_s = 0.0);

/// A table of unit quaternions: t, then NAME_q_w, NAME_q_x, NAME_q_y,
/// NAME_q_z for each name (w >= 0), `digits` significant digits; q[i][k] is
/// name i's at sample k (the chain's orientations, the limb's truth).
/// `extra`: further columns (name, one value per sample) after the
/// quaternions (the limb truth's knee angles).
std::string formatQuaternionTable(
    const std::vector<double>& t, const std::vector<std::string>& names,
    const std::vector<std::vector<Quat>>& q, int digits,
    const std::vector<std::pair<std::string, std::vector<double>>>& extra = {});

/// A chain trial as the wide chain CSV: t, then acc_NAME_x .. gyr_NAME_z
/// for each sensor in order.
std::string formatChainCsv(const ChainTrial& trial);

}  // namespace jointkin
