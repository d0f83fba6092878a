// jointkin: reading the chain CSV of docs/conventions.md: one row per
// sample, a time column t and six columns per sensor,
//   t, acc_<name>_x, acc_<name>_y, acc_<name>_z, gyr_<name>_x, gyr_<name>_y, gyr_<name>_z, ...
// in any order (the sensors in the order of their first column); extra
// columns are ignored, '#' lines and blank lines skipped. Every problem is
// an InputError naming the file, the line and the column.
#pragma once

#include <istream>
#include <string>
#include <string_view>
#include <vector>

#include "jointkin/io/trial_csv.hpp"
#include "jointkin/model/chain_trial.hpp"

namespace jointkin {

/// A sensor's six columns: acc_NAME_x, acc_NAME_y, acc_NAME_z, gyr_NAME_x,
/// gyr_NAME_y, gyr_NAME_z (the reader's and the writer's one rule).
std::vector<std::string> chainColumns(const std::string& sensor);

/// The sensor names of a chain header (acc_<name>_x columns); empty when it
/// has none (e.g. a two-sensor trial's acc1_x ...).
std::vector<std::string> chainSensorNames(const std::vector<std::string>& header);

/// Whether a header is a chain trial's: acc_NAME_x columns and no acc1_x.
bool isChainHeader(const std::vector<std::string>& header);

/// Whether the file's header is a chain header (false when it cannot be
/// read, and for a pipe or FIFO, which is not peeked at).
bool isChainCsv(const std::string& path);

/// Reads and validates a chain trial (timing as readTrialCsv, resampling
/// included); throws InputError.
ChainTrial readChainCsv(const std::string& path, const TrialReadOptions& options = {});

/// A chain trial from samples already read: per sensor its specific
/// forces and rates (moved from), `lines[k]` the file line of sample k;
/// timing checked (and with options.resample resampled) as readChainCsv's.
/// Throws InputError naming `source`.
ChainTrial chainTrialFromSamples(std::string source, std::vector<std::string> names,
                                 std::vector<double> t, std::vector<std::vector<Vec3>>&& acc,
                                 std::vector<std::vector<Vec3>>&& gyr,
                                 const std::vector<long>& lines, const TrialReadOptions& options,
                                 long time_column = 1);

/// Reads a chain CSV row by row (standard input for `filter --online`) with
/// readChainCsv's column and cell checks; timing is the consumer's (it
/// knows the rate). readChainCsv reads its rows with it.
class ChainStreamReader {
 public:
  /// `header`: the fields of the header line, read from `in` (line number
  /// `header_line`). Throws InputError (fewer than two sensors, a column
  /// missing or twice).
  ChainStreamReader(std::istream& in, std::string name, const TrialReadOptions& options,
                    std::vector<std::string> header, long header_line);
  /// The sensors, in the order of their first column.
  const std::vector<std::string>& names() const { return names_; }
  /// The next row: t, and per sensor its specific force [m/s^2] and rate
  /// [rad/s]; `line` its line. False at the end. Throws InputError.
  bool next(double& t, std::vector<Vec3>& acc, std::vector<Vec3>& gyr, long& line);
  long headerLine() const { return header_line_; }
  long timeColumn() const { return static_cast<long>(t_col_) + 1; }

 private:
  std::istream& in_;
  std::string name_;
  std::vector<std::string> header_, names_, col_names_;
  std::size_t t_col_ = 0;
  std::vector<std::size_t> cols_;
  long line_, header_line_;
  double acc_scale_ = 1.0, gyr_scale_ = 1.0;
  std::string text_;
  std::vector<std::string_view> fields_;
};

}  // namespace jointkin
