// jointkin: one IMU per file, and pairing two of them into a trial.
//
// Generic per-sensor CSV: t, acc_x, acc_y, acc_z, gyr_x, gyr_y, gyr_z (same
// rules as the trial CSV: columns by name, '#' comments, SI units unless
// --acc-unit/--gyr-unit). Pairing (`jointkin pair`, `--imu1/--imu2`):
//   - a constant clock offset of sensor 2 (given; default 0, both files on
//     one clock) is added to sensor 2's times;
//   - only the overlapping span is kept, resampled (linear) to a common rate
//     (default: the lower of the two);
//   - dropouts of at most max_gap samples are interpolated and counted;
//     longer ones are an error naming the file and line, or, with
//     split_at_gaps, split the output into separate trials.
#pragma once

#include <string>
#include <vector>

#include "jointkin/io/trial_csv.hpp"
#include "jointkin/model/imu_trial.hpp"

namespace jointkin {

struct SingleImu {
  std::string source;
  std::vector<double> t;
  std::vector<long> lines;
  Eigen::Matrix3Xd acc, gyr;  ///< [m/s^2], [rad/s]
  double rate_hz = 0.0;       ///< from the median step
  std::size_t size() const { return t.size(); }
};

/// Reads a generic per-sensor CSV; throws InputError naming file, line, column.
SingleImu readImuCsv(const std::string& path, const TrialReadOptions& options = {});

struct PairOptions {
  double rate_hz = 0.0;         ///< common rate [Hz]; 0 = the lower of the two
  int max_gap = 3;              ///< dropouts of at most this many samples are interpolated
  bool split_at_gaps = false;   ///< longer dropouts split the trial instead of failing
  double clock_offset_s = 0.0;  ///< added to sensor 2's time stamps [s]
};

struct PairResult {
  std::vector<ImuTrial> trials;                      ///< one, or the pieces between long gaps
  double clock_offset_s = 0.0;                       ///< t2 + offset = t1 on the common clock
  std::size_t interpolated1 = 0, interpolated2 = 0;  ///< samples filled in
  std::vector<std::string> warnings;
};

PairResult pairImus(const SingleImu& imu1, const SingleImu& imu2, const PairOptions& options = {});

}  // namespace jointkin
