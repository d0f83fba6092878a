#include "jointkin/jointkin.hpp"

#include <cmath>

#include "jointkin/io/text_file.hpp"
#include "jointkin/model/trial_check.hpp"

namespace jointkin {

const char* version() { return JOINTKIN_VERSION; }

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
  if (!std::isfinite(t0)) throw InputError(source, 0, 0, "start time t0 is not finite");
  ImuTrial trial;
  trial.source = source;
  trial.resize(n);
  const double acc_scale = unitScale(read.acc_unit), gyr_scale = unitScale(read.gyr_unit);
  const struct {
    const double* data;
    Eigen::Matrix3Xd* out;
    const char* name;
    bool gyro;
  } arrays[4] = {{acc1, &trial.acc1, "acc1", false},
                 {gyr1, &trial.gyr1, "gyr1", true},
                 {acc2, &trial.acc2, "acc2", false},
                 {gyr2, &trial.gyr2, "gyr2", true}};
  static const char* axes[3] = {"_x", "_y", "_z"};
  std::vector<long> lines(n);
  for (std::size_t k = 0; k < n; ++k) {
    lines[k] = static_cast<long>(k) + 1;
    trial.t[k] = t ? t[k] : t0 + static_cast<double>(k) / rate_hz;
    if (!std::isfinite(trial.t[k])) {
      throw InputError(source, lines[k], 0, "t: time stamp is not finite");
    }
    for (const auto& a : arrays) {
      for (int i = 0; i < 3; ++i) {
        const double v = a.data[3 * k + static_cast<std::size_t>(i)];
        const std::string name = std::string(a.name) + axes[i];
        if (!std::isfinite(v)) {
          throw InputError(source, lines[k], 0,
                           "column '" + name + "': non-finite value (NaN/inf are not allowed)");
        }
        (*a.out)(i, static_cast<Eigen::Index>(k)) =
            sensorValue(v, a.gyro ? gyr_scale : acc_scale, a.gyro, name, source, lines[k], 0);
      }
    }
  }
  validateTiming(trial, lines, read, nullptr, 0);
  return trial;
}

JointAngles estimate(const ImuTrial& trial, const EstimateOptions& options) {
  PipelineOptions p = options.pipeline;
  if (options.still_s > 0.0 && options.still_s >= trial.duration()) {
    throw InputError::badSetting(Setting::StaticSeconds,
                                 "the still start (" + shortNumber(options.still_s) +
                                     " s) must be shorter than the trial (" +
                                     shortNumber(trial.duration()) + " s)");
  }
  p.stream.static_s = options.still_s;
  const TrialCheck check = checkTrial(trial, options.still_s);
  const PipelineResult res = estimateJointAngles(trial, check, p);
  JointAngles a;
  a.method = res.method;
  a.t = trial.t;
  a.q_GS1 = res.q_GS1;
  a.q_GS2 = res.q_GS2;
  a.q_S1S2 = res.relative();
  a.euler = options.euler;
  a.angles_deg.reserve(a.q_S1S2.size());
  for (const Quat& q : a.q_S1S2) {
    a.angles_deg.push_back(eulerDegrees(q, a.euler));
  }
  a.sigma_rad = res.sigma_rel;
  a.calibration = res.calibration;
  a.calibration_source = res.calibration_source;
  a.calibration_covariance = res.calibration_covariance;
  a.warnings = check.warnings;
  a.report = pipelineReport(trial, check, p, res);
  return a;
}

AnglesTable anglesTable(const JointAngles& a) {
  AnglesTable table;
  table.t = a.t;
  table.q_S1S2 = a.q_S1S2;
  table.sigma_rad = a.sigma_rad;
  table.euler = a.euler;
  return table;
}

JointAngles smooth(const ImuTrial& trial, const EstimateOptions& options) {
  EstimateOptions o = options;
  o.pipeline.method = "smooth";
  return estimate(trial, o);
}

JointAngles filter(const ImuTrial& trial, const EstimateOptions& options) {
  EstimateOptions o = options;
  o.pipeline.method = "filter";
  return estimate(trial, o);
}

void filterStream(TrialStreamReader& reader, StreamFilter& filter,
                  const std::function<void(const std::vector<AngleRow>&)>& emit) {
  std::vector<AngleRow> rows;
  auto hand_on = [&]() {
    for (std::size_t i = 0; i < rows.size(); ++i) {
      if (!rows[i].q_S1S2.coeffs().allFinite() || !rows[i].sigma_rad.allFinite()) {
        const double t = rows[i].t;
        rows.resize(i);  // the good rows before it
        if (!rows.empty()) emit(rows);
        throw EstimationError("the filter diverged (NaN) at t = " + shortNumber(t) +
                              " s; the stream ends here");
      }
    }
    if (!rows.empty()) emit(rows);
    rows.clear();
  };
  TrialRow row;
  try {
    while (reader.next(row)) {
      filter.push(row, rows);
      if (!rows.empty()) hand_on();
    }
  } catch (const InputError&) {
    // Everything before the bad row (the last two rows with the end-of-stream
    // differences), then the error ends the stream.
    try {
      filter.finish(rows);
    } catch (const EstimationError&) {
      // too short to calibrate: nothing to hand on
    }
    hand_on();
    throw;
  }
  filter.finish(rows);
  hand_on();
}

}  // namespace jointkin
