#include "jointkin/io/imu_csv.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>

#include "jointkin/error.hpp"
#include "jointkin/io/text_file.hpp"

namespace jointkin {

namespace {

const char* kCols[] = {"t", "acc_x", "acc_y", "acc_z", "gyr_x", "gyr_y", "gyr_z"};

double medianStep(const std::vector<double>& t) {
  std::vector<double> d;
  for (std::size_t k = 1; k < t.size(); ++k) d.push_back(t[k] - t[k - 1]);
  std::nth_element(d.begin(), d.begin() + static_cast<long>(d.size() / 2), d.end());
  return d[d.size() / 2];
}

}  // namespace

SingleImu readImuCsv(const std::string& path, const TrialReadOptions& options) {
  std::ifstream in = openInputFile(path);
  long line = 0;
  const auto names = readHeaderFields(in, line, path);
  if (names.empty()) throw InputError(path, 0, 0, "empty file: no header");
  std::size_t col[7];
  for (int k = 0; k < 7; ++k) {
    const auto it = std::find(names.begin(), names.end(), kCols[k]);
    if (it == names.end()) {
      throw InputError(path, line, 0,
                       std::string("missing column '") + kCols[k] +
                           "' in the header (per-sensor CSV: t, acc_x, acc_y, "
                           "acc_z, gyr_x, gyr_y, gyr_z)");
    }
    col[k] = static_cast<std::size_t>(it - names.begin());
  }
  const double as = unitScale(options.acc_unit), gs = unitScale(options.gyr_unit);
  SingleImu imu;
  imu.source = path;
  std::vector<double> v;
  std::string text;
  std::vector<std::string_view> f;
  while (nextContentLine(in, text, line, path)) {
    splitFieldViews(text, ',', f);
    checkRowWidth(f.size(), names.size(), path, line);
    double r[7];
    for (int k = 0; k < 7; ++k) {
      const std::string_view c = f[col[k]];
      r[k] = parseFiniteCell(c.data(), c.data() + c.size(), kCols[k], path, line,
                             static_cast<long>(col[k]) + 1);
    }
    if (!imu.t.empty() && !(r[0] > imu.t.back())) {
      throw InputError(path, line, static_cast<long>(col[0]) + 1,
                       "time is not strictly increasing: t = " + shortNumber(r[0]) + " s after " +
                           shortNumber(imu.t.back()) + " s");
    }
    imu.t.push_back(r[0]);
    imu.lines.push_back(line);
    for (int k = 1; k < 7; ++k) {
      v.push_back(sensorValue(r[k], k <= 3 ? as : gs, k > 3, kCols[k], path, line,
                              static_cast<long>(col[k]) + 1));
    }
  }
  finishImuRead(imu, v, options.min_samples, line);
  return imu;
}

void finishImuRead(SingleImu& imu, const std::vector<double>& values, std::size_t min_samples,
                   long last_line) {
  if (imu.t.size() < std::max<std::size_t>(min_samples, 2)) {
    throw InputError(imu.source, last_line, 0, "too few samples: " + std::to_string(imu.t.size()));
  }
  const auto n = static_cast<Eigen::Index>(imu.t.size());
  imu.acc.resize(3, n);
  imu.gyr.resize(3, n);
  for (Eigen::Index k = 0; k < n; ++k) {
    const double* r = &values[static_cast<std::size_t>(6 * k)];
    imu.acc.col(k) << r[0], r[1], r[2];
    imu.gyr.col(k) << r[3], r[4], r[5];
  }
  imu.rate_hz = 1.0 / medianStep(imu.t);
  if (imu.rate_hz < 1.0) {
    // A time column in ms read as s: 0.1 Hz, then "the recordings do not overlap".
    throw InputError(imu.source, imu.lines.size() > 1 ? imu.lines[1] : 0, 0,
                     "the time stamps step by " + shortNumber(1.0 / imu.rate_hz) +
                         " (median): " + shortNumber(imu.rate_hz) +
                         " Hz; jointkin reads the time in seconds (is the column in ms or us?)");
  }
}

}  // namespace jointkin
