// jointkin: one IMU per file, and pairing two of them into a trial.
//
// Formats (readImuFile detects them): the generic per-sensor CSV (t, acc_x,
// acc_y, acc_z, gyr_x, gyr_y, gyr_z; same rules as the trial CSV: columns by
// name, '#' comments, SI units unless --acc-unit/--gyr-unit), Xsens MT Manager
// text exports and Movella DOT CSV exports (imu_formats.cpp).
// Pairing (`jointkin pair`, `--imu1/--imu2`):
//   - by packet counter when both files share one (pair_by), else by time
//     stamps with a constant clock offset of sensor 2 added to its times
//     (given, or estimated: estimation/clock_offset.hpp);
//   - only the overlapping span is kept, resampled (linear) to a common rate
//     (default: the lower of the two);
//   - dropouts of at most max_gap samples are interpolated and counted;
//     longer ones are an error naming the file and line, or, with
//     split_at_gaps, split the output into separate trials.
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

/// How the samples of the two files are matched.
enum class PairBy {
  Auto,     ///< packet counter when both files are MT Manager exports with overlapping
            ///< counters (one recording of one Xsens system), else time stamps
  Time,     ///< time stamps (+ clock offset)
  Counter,  ///< packet counter: equal counters were sampled together
};

/// Where sensor 2's clock offset comes from (time-stamp pairing).
enum class OffsetMode {
  Auto,      ///< estimate; files that overlap in time are taken to share a clock and keep
             ///< offset 0 unless the estimate differs by more than 1.5 samples; files that
             ///< do not overlap are aligned by the estimate
  Estimate,  ///< always apply the estimate
  Given,     ///< clock_offset_s
};

struct PairOptions {
  double rate_hz = 0.0;         ///< common rate [Hz]; 0 = the lower of the two
  int max_gap = 3;              ///< dropouts of at most this many samples are interpolated
  bool split_at_gaps = false;   ///< longer dropouts split the trial instead of failing
  double clock_offset_s = 0.0;  ///< added to sensor 2's time stamps [s] (pairImus uses it as is)
  PairBy pair_by = PairBy::Auto;
  OffsetMode offset_mode = OffsetMode::Given;
  double max_offset_s = 1.0;  ///< estimation searches nominal +- this [s]
};

/// The clock-offset estimate (estimation/clock_offset.hpp), when one was made.
struct ClockOffsetCheck {
  bool estimated = false;
  bool applied = false;     ///< the estimate is the offset used
  double estimate_s = 0.0;  ///< add to sensor 2's times
  double nominal_s = 0.0;   ///< centre of the search
  double residual = 0.0;    ///< joint-centre residual RMS at the estimate [m/s^2]
  double sharpness = 0.0;   ///< best residual away from the estimate / at it (>1)
  bool reliable = false;
};

struct PairResult {
  std::vector<ImuTrial> trials;           ///< one, or the pieces between long gaps
  double clock_offset_s = 0.0;            ///< t2 + offset = t1 on the common clock
  std::string paired_by = "time stamps";  ///< or "packet counter"
  ClockOffsetCheck offset_check;
  std::size_t interpolated1 = 0, interpolated2 = 0;  ///< samples filled in
  std::vector<std::string> warnings;
};

/// Whether pairImus matches the two by packet counter (options.pair_by, and
/// for Auto: both MT Manager exports with overlapping counters).
bool pairsByCounter(const SingleImu& imu1, const SingleImu& imu2, const PairOptions& options);

PairResult pairImus(const SingleImu& imu1, const SingleImu& imu2, const PairOptions& options = {});

}  // namespace jointkin
