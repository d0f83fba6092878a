// jointkin: reading a trial CSV row by row (standard input for `filter
// --online`), with the checks of the whole-file reader.
#pragma once

#include <istream>
#include <string>
#include <vector>

#include "jointkin/io/trial_csv.hpp"

namespace jointkin {

/// Reads a trial CSV line by line from a stream (standard input for
/// `filter --online`), with the same column and cell checks as
/// readTrialCsv. Timing is checked by the consumer, which knows the rate.
class TrialStreamReader {
 public:
  /// Reads up to and including the header; throws InputError.
  TrialStreamReader(std::istream& in, std::string name, const TrialReadOptions& options);
  /// The same when the header (fields, line number) was read from `in` already.
  TrialStreamReader(std::istream& in, std::string name, const TrialReadOptions& options,
                    std::vector<std::string> header, long header_line);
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

}  // namespace jointkin
