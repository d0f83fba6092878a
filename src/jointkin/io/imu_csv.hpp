// jointkin: one IMU per file (pairing two of them: pairing/pair.hpp).
//
// Formats (readImuFile detects them): the generic per-sensor CSV (t, acc_x,
// acc_y, acc_z, gyr_x, gyr_y, gyr_z; same rules as the trial CSV: columns by
// name, '#' comments, SI units unless the options name other units), Xsens MT
// Manager text exports and Movella DOT CSV exports (imu_formats.cpp).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "jointkin/io/trial_csv.hpp"
#include "jointkin/model/imu_trial.hpp"

namespace jointkin {

/// Per-sensor file formats, detected from the file's first lines
/// (docs/formats.md says what was verified about each and from where).
enum class ImuFormat {
  Generic,         ///< t, acc_x..acc_z, gyr_x..gyr_z (comma-separated, SI unless told)
  XsensMtManager,  ///< MT Manager text export: '//' lines, tab-separated, Acc_X.., Gyr_X..
  MovellaDot,      ///< Movella (Xsens) DOT CSV export: metadata lines, PacketCounter, ...
};
const char* formatName(ImuFormat f);

struct SingleImu {
  std::string source;
  ImuFormat format = ImuFormat::Generic;
  std::vector<double> t;  ///< [s], on the file's own clock
  std::vector<long> lines;
  Eigen::Matrix3Xd acc, gyr;          ///< [m/s^2], [rad/s]
  double rate_hz = 0.0;               ///< from the median step
  double header_rate_hz = 0.0;        ///< stated in the file's metadata (0: not stated)
  std::vector<std::int64_t> counter;  ///< packet counter, unwrapped (empty: none)
  std::string time_source = "t";      ///< column the times came from
  std::vector<std::string> warnings;
  std::size_t size() const { return t.size(); }
};

/// Reads a generic per-sensor CSV; throws InputError naming file, line, column.
SingleImu readImuCsv(const std::string& path, const TrialReadOptions& options = {});

/// The readers' common end: `values` holds acc (3) and gyr (3) per sample,
/// in SI units; fills acc, gyr and rate_hz (median step). Throws InputError
/// with fewer than min_samples samples.
void finishImuRead(SingleImu& imu, const std::vector<double>& values, std::size_t min_samples,
                   long last_line);

/// Reads a per-sensor file of any supported format (detected). Units: the
/// format's documented ones unless options say otherwise (acc/gyr_unit_given).
SingleImu readImuFile(const std::string& path, const TrialReadOptions& options = {});

}  // namespace jointkin
