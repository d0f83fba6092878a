// jointkin: a trial from arrays (the library's and the Python module's entry
// for data already in memory), checked as the trial CSV reader checks rows.
#include "jointkin/io/trial_arrays.hpp"

#include <algorithm>
#include <cmath>

#include "jointkin/error.hpp"
#include "jointkin/io/text_file.hpp"
#include "jointkin/io/trial_csv.hpp"
#include "jointkin/io/units.hpp"

namespace jointkin {

namespace {

/// The channel names of the arrays, as the trial CSV's columns.
const std::string& channelName(int sensor_array, int axis) {
  static const std::string names[4][3] = {{"acc1_x", "acc1_y", "acc1_z"},
                                          {"gyr1_x", "gyr1_y", "gyr1_z"},
                                          {"acc2_x", "acc2_y", "acc2_z"},
                                          {"gyr2_x", "gyr2_y", "gyr2_z"}};
  return names[sensor_array][axis];
}

}  // namespace

TrialRow rowFromArrays(double t, const double* acc1, const double* gyr1, const double* acc2,
                       const double* gyr2, long line, const std::string& source,
                       const TrialReadOptions& read) {
  if (!std::isfinite(t)) throw InputError(source, line, 0, "t: time stamp is not finite");
  TrialRow row;
  row.t = t;
  row.line = line;
  const double* in[4] = {acc1, gyr1, acc2, gyr2};
  Vec3* out[4] = {&row.acc1, &row.gyr1, &row.acc2, &row.gyr2};
  for (int a = 0; a < 4; ++a) {
    const bool gyro = a % 2 == 1;
    const double scale = gyro ? unitScale(read.gyr_unit) : unitScale(read.acc_unit);
    for (int i = 0; i < 3; ++i) {
      const double v = in[a][i];
      const std::string& name = channelName(a, i);
      if (!std::isfinite(v)) {
        throw InputError(source, line, 0,
                         "column '" + name + "': non-finite value (NaN/inf are not allowed)");
      }
      (*out[a])[i] = sensorValue(v, scale, gyro, name, source, line, 0);
    }
  }
  return row;
}

ImuTrial trialFromArrays(const double* acc1, const double* gyr1, const double* acc2,
                         const double* gyr2, std::size_t n, double rate_hz, const double* t,
                         double t0, const std::string& source, const TrialReadOptions& read) {
  if (!acc1 || !gyr1 || !acc2 || !gyr2) throw InputError(source, 0, 0, "missing sensor array");
  if (n < read.min_samples) {
    throw InputError(source, 0, 0,
                     "too few samples: " + std::to_string(n) + " (at least " +
                         std::to_string(read.min_samples) + " needed)");
  }
  if (!t && !(rate_hz > 0.0 && std::isfinite(rate_hz))) {
    throw InputError::badSetting(Setting::Rate, "the sampling rate must be positive and finite");
  }
  if (!t && (rate_hz < kMinArrayRate || rate_hz > kMaxArrayRate)) {
    throw InputError::badSetting(Setting::Rate, "rate_hz " + shortNumber(rate_hz) +
                                                    " Hz: a sampling rate is within 1 Hz - 100 kHz");
  }
  if (t && n >= 2 && rate_hz > 0.0 && std::isfinite(rate_hz)) {
    // Given both: they must agree (a rate_hz of 50 on 100-Hz data gave 121-163 deg).
    std::vector<double> steps(n - 1);
    for (std::size_t k = 1; k < n; ++k) steps[k - 1] = t[k] - t[k - 1];
    std::nth_element(steps.begin(), steps.begin() + static_cast<long>(steps.size() / 2), steps.end());
    const double from_t = 1.0 / steps[steps.size() / 2];
    if (std::isfinite(from_t) && std::abs(from_t / rate_hz - 1.0) > 0.02) {
      throw InputError::badSetting(Setting::Rate,
                                   "rate_hz " + shortNumber(rate_hz) + " Hz contradicts t, whose median step gives " +
                                       shortNumber(from_t) + " Hz (t in seconds?)");
    }
  }
  if (!std::isfinite(t0)) throw InputError(source, 0, 0, "start time t0 is not finite");
  ImuTrial trial;
  trial.source = source;
  trial.resize(n);
  std::vector<long> lines(n);
  for (std::size_t k = 0; k < n; ++k) {
    lines[k] = static_cast<long>(k) + 1;
    const TrialRow r =
        rowFromArrays(t ? t[k] : t0 + static_cast<double>(k) / rate_hz, acc1 + 3 * k,
                      gyr1 + 3 * k, acc2 + 3 * k, gyr2 + 3 * k, lines[k], source, read);
    const auto c = static_cast<Eigen::Index>(k);
    trial.t[k] = r.t;
    trial.acc1.col(c) = r.acc1;
    trial.gyr1.col(c) = r.gyr1;
    trial.acc2.col(c) = r.acc2;
    trial.gyr2.col(c) = r.gyr2;
  }
  validateTiming(trial, lines, read, nullptr, 0);
  return trial;
}

}  // namespace jointkin
