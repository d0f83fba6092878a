// jointkin: reading the trial CSV of docs/conventions.md (row by row:
// trial_stream.hpp; writing: trial_writer.hpp; units: units.hpp).
//
// Columns are found by name in any order; extra columns are ignored; lines
// starting with '#' (and blank lines) are skipped. Every problem is an
// InputError naming the file, the line and the column.
#pragma once

#include <istream>
#include <string>
#include <vector>

#include "jointkin/io/units.hpp"
#include "jointkin/model/imu_trial.hpp"

namespace jointkin {

struct TrialReadOptions {
  AccUnit acc_unit = AccUnit::MetersPerSecond2;  ///< unit of acc* columns in the file
  GyrUnit gyr_unit = GyrUnit::RadPerSecond;      ///< unit of gyr* columns in the file
  /// Set when the user named the unit: it then overrides a vendor format's
  /// documented unit (per-sensor exports).
  bool acc_unit_given = false, gyr_unit_given = false;
  /// Allowed deviation of a time step from the median step, as a fraction of
  /// it (0.25: steps of 0.75..1.25 dt pass; larger ones are gaps).
  double time_tolerance = 0.25;
  /// Linearly interpolate gaps and jitter onto a uniform grid at the median
  /// rate instead of rejecting them.
  bool resample = false;
  /// Fewer samples than this is an error.
  std::size_t min_samples = 20;
};

/// The required columns: t and 3 x 4 sensor channels.
inline constexpr int kTrialColumns = 13;
/// The required column names, in canonical order.
const std::vector<std::string>& trialColumns();

/// Reads and validates a trial; throws InputError.
ImuTrial readTrialCsv(const std::string& path, const TrialReadOptions& options = {},
                      TrialReadInfo* info = nullptr);

/// 1-based column of each required field (canonical order) in a header;
/// throws InputError naming `path` and `line` (missing, duplicate, no header).
std::vector<long> mapTrialHeader(const std::vector<std::string>& names, const std::string& path,
                                 long line);

/// Throws InputError (truncated row / more columns than the header) unless
/// a row has exactly `want` fields.
void checkRowWidth(std::size_t have, std::size_t want, const std::string& path, long line);

/// One cell of a trial row (column k of trialColumns()), checked: a finite
/// number. Throws InputError naming path, line and column.
double parseTrialCell(const char* begin, const char* end, int k, const std::string& path, long line,
                      long column);

/// Validates the time column of an already-read trial (strictly increasing,
/// uniform within tolerance) and sets rate_hz. `lines[k]` is the file line
/// of sample k (for messages; may be empty). With options.resample, resamples
/// instead of failing on gaps. Shared by all readers.
void validateTiming(ImuTrial& trial, const std::vector<long>& lines,
                    const TrialReadOptions& options, TrialReadInfo* info, long time_column = 1);

/// The same for time stamps `t` (of file `path`) and any number of 3 x n
/// channels resampled with them; returns the rate [Hz].
double validateTiming(std::vector<double>& t, const std::vector<Eigen::Matrix3Xd*>& channels,
                      const std::string& path, const std::vector<long>& lines,
                      const TrialReadOptions& options, TrialReadInfo* info, long time_column = 1);

}  // namespace jointkin
