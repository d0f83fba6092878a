#include "jointkin/io/trial_stream.hpp"

#include "jointkin/error.hpp"
#include "jointkin/io/text_file.hpp"

namespace jointkin {

TrialStreamReader::TrialStreamReader(std::istream& in, std::string name,
                                     const TrialReadOptions& options)
    : in_(in), name_(std::move(name)) {
  acc_scale_ = unitScale(options.acc_unit);
  gyr_scale_ = unitScale(options.gyr_unit);
  names_ = readHeaderFields(in_, line_, name_);
  if (names_.empty()) throw InputError(name_, 0, 0, "empty input: no header");
  file_col_ = mapTrialHeader(names_, name_, line_);
}

TrialStreamReader::TrialStreamReader(std::istream& in, std::string name,
                                     const TrialReadOptions& options,
                                     std::vector<std::string> header, long header_line)
    : in_(in), name_(std::move(name)), names_(std::move(header)), line_(header_line) {
  acc_scale_ = unitScale(options.acc_unit);
  gyr_scale_ = unitScale(options.gyr_unit);
  if (names_.empty()) throw InputError(name_, 0, 0, "empty input: no header");
  file_col_ = mapTrialHeader(names_, name_, line_);
}

bool TrialStreamReader::next(TrialRow& row) {
  std::string text;
  std::vector<std::string_view> f;
  while (nextContentLine(in_, text, line_, name_)) {
    splitFieldViews(text, ',', f);
    checkRowWidth(f.size(), names_.size(), name_, line_);
    double v[kTrialColumns];
    for (int k = 0; k < kTrialColumns; ++k) {
      const std::string_view cell =
          f[static_cast<std::size_t>(file_col_[static_cast<std::size_t>(k)] - 1)];
      const long col = file_col_[static_cast<std::size_t>(k)];
      v[k] = parseTrialCell(cell.data(), cell.data() + cell.size(), k, name_, line_, col);
      if (k > 0) {
        const bool gyro = (k - 1) % 6 >= 3;
        v[k] = sensorValue(v[k], gyro ? gyr_scale_ : acc_scale_, gyro,
                           trialColumns()[static_cast<std::size_t>(k)], name_, line_, col);
      }
    }
    row.t = v[0];
    row.acc1 = Vec3(v[1], v[2], v[3]);
    row.gyr1 = Vec3(v[4], v[5], v[6]);
    row.acc2 = Vec3(v[7], v[8], v[9]);
    row.gyr2 = Vec3(v[10], v[11], v[12]);
    row.line = line_;
    return true;
  }
  return false;
}


}  // namespace jointkin
