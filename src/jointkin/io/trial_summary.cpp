#include "jointkin/io/trial_summary.hpp"

#include "jointkin/math/quaternion.hpp"

namespace jointkin {

namespace {

Json sensorJson(const SensorStillStats& s) {
  Json v = Json::object();
  v["gyr_bias"] = s.gyr_bias;
  v["gyr_bias_deg_s"] = Vec3(s.gyr_bias * kDegPerRad);
  v["gyr_noise_std"] = s.gyr_noise_std;
  v["acc_mean"] = s.acc_mean;
  v["acc_magnitude"] = s.acc_magnitude;
  v["acc_noise_std"] = s.acc_noise_std;
  return v;
}

}  // namespace

Json trialSummaryJson(const ImuTrial& trial, const TrialCheck& check) {
  Json v = Json::object();
  v["input"] = trial.source;
  v["samples"] = trial.size();
  v["rate_hz"] = trial.rate_hz;
  v["duration_s"] = trial.duration() + trial.dt();
  v["t_start"] = trial.t.front();
  v["t_end"] = trial.t.back();
  Json& periods = v["still_periods"] = Json::array();
  for (const auto& p : check.still_periods) {
    Json pj = Json::object();
    pj["start_s"] = p.t_begin;
    pj["end_s"] = p.t_end;
    pj["duration_s"] = p.duration();
    periods.push_back(pj);
  }
  if (check.initial) {
    Json& in = v["initial_still"];
    in["start_s"] = check.initial->period.t_begin;
    in["end_s"] = check.initial->period.t_end;
    in["samples"] = check.initial->period.end - check.initial->period.begin;
    in["sensor1"] = sensorJson(check.initial->s1);
    in["sensor2"] = sensorJson(check.initial->s2);
  } else {
    v["initial_still"] = nullptr;
  }
  v["sampling"] = samplingJson(detectSampling(trial));
  v["warnings"] = check.warnings;
  return v;
}

Json samplingJson(const TrialSampling& s) {
  Json v = Json::object();
  for (int i = 1; i <= 2; ++i) {
    const SensorSampling& ss = i == 1 ? s.sensor1 : s.sensor2;
    for (const auto& [name, c] : {std::pair{"acc", &ss.acc}, std::pair{"gyr", &ss.gyr}}) {
      Json e = Json::object();
      e["kind"] = c->kind;
      e["native_hz"] = c->native_hz;
      e["flat_fraction"] = c->flat_fraction;
      e["knots"] = c->knots;
      if (c->knots > 0) e["interpolant"] = c->interpolant;
      v[std::string(name) + std::to_string(i)] = std::move(e);
    }
  }
  return v;
}

}  // namespace jointkin
