// jointkin: reading the trial CSV of docs/conventions.md.
//
// Columns are found by name in any order; extra columns are ignored; lines
// starting with '#' (and blank lines) are skipped. Every problem is an
// InputError naming the file, the line and the column.
#pragma once

#include <istream>
#include <string>
#include <vector>

#include "jointkin/math/quaternion.hpp"
#include "jointkin/model/imu_trial.hpp"

namespace jointkin {

enum class AccUnit { MetersPerSecond2, G };
enum class GyrUnit { RadPerSecond, DegPerSecond };

/// Standard gravity used for --acc-unit g [m/s^2].
inline constexpr double kStandardGravity = 9.80665;

/// Factor from the file's unit to SI (m/s^2, rad/s).
inline double unitScale(AccUnit u) { return u == AccUnit::G ? kStandardGravity : 1.0; }
inline double unitScale(GyrUnit u) { return u == GyrUnit::DegPerSecond ? kPi / 180.0 : 1.0; }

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

/// The required column names, in canonical order.
const std::vector<std::string>& trialColumns();

/// What the reader noticed without failing (e.g. the number of samples
/// filled in by resampling).
struct TrialReadInfo {
  std::size_t resampled_gaps = 0;  ///< time steps outside tolerance that were resampled
  std::size_t comment_lines = 0;
};

/// Reads and validates a trial; throws InputError.
ImuTrial readTrialCsv(const std::string& path, const TrialReadOptions& options = {},
                      TrialReadInfo* info = nullptr);

/// The trial as the canonical wide CSV (header, then one row per sample).
std::string formatTrialCsv(const ImuTrial& trial);
/// Sensor 1 or 2 of a trial as a generic per-sensor CSV (t, acc_x, ..., gyr_z),
/// with `time_offset_s` added to the times (a clock of its own).
std::string formatImuCsv(const ImuTrial& trial, int sensor, double time_offset_s = 0.0);

/// Parses the unit options' spellings ("m/s2", "m/s^2", "g"; "rad/s", "deg/s").
AccUnit parseAccUnit(const std::string& s);
GyrUnit parseGyrUnit(const std::string& s);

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

/// One row of a trial, in SI units.
struct TrialRow {
  double t = 0.0;
  Vec3 acc1, gyr1, acc2, gyr2;
  long line = 0;  ///< line in the input
};

/// Reads a trial CSV line by line from a stream (standard input for
/// `filter --online`), with the same column and cell checks as
/// readTrialCsv. Timing is checked by the consumer, which knows the rate.
class TrialStreamReader {
 public:
  /// Reads up to and including the header; throws InputError.
  TrialStreamReader(std::istream& in, std::string name, const TrialReadOptions& options);
  /// The next row; false at the end of the input. Throws InputError.
  bool next(TrialRow& row);
  const std::string& name() const { return name_; }
  /// The 1-based file column of t (for messages).
  long timeColumn() const { return file_col_.empty() ? 1 : file_col_[0]; }

 private:
  std::istream& in_;
  std::string name_;
  std::vector<std::string> names_;
  std::vector<long> file_col_;
  long line_ = 0;
  double acc_scale_ = 1.0, gyr_scale_ = 1.0;
};

/// The rows as a trial (rate_hz as given; 0 = not known yet).
ImuTrial trialFromRows(const std::vector<TrialRow>& rows, const std::string& source,
                       double rate_hz = 0.0);

/// Validates the time column of an already-read trial (strictly increasing,
/// uniform within tolerance) and sets rate_hz. `lines[k]` is the file line
/// of sample k (for messages; may be empty). With options.resample, resamples
/// instead of failing on gaps. Shared by all readers.
void validateTiming(ImuTrial& trial, const std::vector<long>& lines,
                    const TrialReadOptions& options, TrialReadInfo* info, long time_column = 1);

}  // namespace jointkin
