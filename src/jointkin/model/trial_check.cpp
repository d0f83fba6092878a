#include "jointkin/model/trial_check.hpp"

#include <cstdio>

namespace jointkin {

TrialCheck checkTrial(const ImuTrial& trial, double static_seconds, const TrialReadInfo& read_info,
                      const StillOptions& opt) {
  TrialCheck c;
  c.still_periods = findStillPeriods(trial, opt);
  c.initial = initialStill(trial, c.still_periods, static_seconds, opt);
  c.warnings = unitWarnings(trial, c.initial);
  if (!c.initial) {
    c.warnings.push_back(
        "no still period at the start: gyro bias cannot be estimated (assumed 0) and noise "
        "levels fall back to defaults; give --static-seconds if the start is still");
  } else if (c.initial->period.duration() < 1.0) {
    char buf[160];
    std::snprintf(buf, sizeof buf,
                  "the initial still period is short (%.2f s): gyro bias and noise estimates "
                  "are rough",
                  c.initial->period.duration());
    c.warnings.emplace_back(buf);
  }
  if (read_info.resampled_gaps > 0) {
    c.warnings.push_back(
        "resampled onto a uniform grid: " + std::to_string(read_info.resampled_gaps) +
        " time steps were outside the tolerance");
  }
  return c;
}

namespace {

json::Value sensorJson(const SensorStillStats& s) {
  json::Value v = json::Value::object();
  v["gyr_bias"] = s.gyr_bias;
  v["gyr_bias_deg_s"] = Vec3(s.gyr_bias * kDegPerRad);
  v["gyr_noise_std"] = s.gyr_noise_std;
  v["acc_mean"] = s.acc_mean;
  v["acc_magnitude"] = s.acc_magnitude;
  v["acc_noise_std"] = s.acc_noise_std;
  return v;
}

}  // namespace

json::Value trialSummaryJson(const ImuTrial& trial, const TrialCheck& check) {
  json::Value v = json::Value::object();
  v["input"] = trial.source;
  v["samples"] = trial.size();
  v["rate_hz"] = trial.rate_hz;
  v["duration_s"] = trial.duration() + trial.dt();
  v["t_start"] = trial.t.front();
  v["t_end"] = trial.t.back();
  json::Value& periods = v["still_periods"] = json::Value::array();
  for (const auto& p : check.still_periods) {
    json::Value pj = json::Value::object();
    pj["start_s"] = p.t_begin;
    pj["end_s"] = p.t_end;
    pj["duration_s"] = p.duration();
    periods.push(pj);
  }
  if (check.initial) {
    json::Value& in = v["initial_still"];
    in["start_s"] = check.initial->period.t_begin;
    in["end_s"] = check.initial->period.t_end;
    in["samples"] = check.initial->period.end - check.initial->period.begin;
    in["sensor1"] = sensorJson(check.initial->s1);
    in["sensor2"] = sensorJson(check.initial->s2);
  } else {
    v["initial_still"] = nullptr;
  }
  v["warnings"] = check.warnings;
  return v;
}

}  // namespace jointkin
