#include "common.hpp"

#include <spdlog/spdlog.h>

#include "jointkin/error.hpp"

namespace jointkin::cli {

void TrialInput::addOptions(CLI::App* app, bool trial_required) {
  app->add_option("trial", path,
                  "Trial CSV (docs/conventions.md): t, acc1_*, gyr1_*, acc2_*, gyr2_*" +
                      std::string(trial_required ? " (or --imu1/--imu2)" : ""));
  app->add_option("--imu1", imu1,
                  "Instead of TRIAL: sensor 1's own CSV (t, acc_x..., gyr_x...; proximal)");
  app->add_option("--imu2", imu2, "Instead of TRIAL: sensor 2's own CSV (distal)");
  addPairOptions(app, pair);
  app->add_option("--acc-unit", acc_unit, "Accelerometer unit in the file: m/s2 or g")
      ->capture_default_str();
  app->add_option("--gyr-unit", gyr_unit, "Gyroscope unit in the file: rad/s or deg/s")
      ->capture_default_str();
  app->add_flag("--resample", resample,
                "Interpolate gaps and irregular steps onto a uniform grid instead of failing");
  app->add_option("--time-tolerance", time_tolerance,
                  "Allowed deviation of a time step from the median step, as a fraction")
      ->capture_default_str()
      ->check(CLI::Range(0.01, 0.9));
  app->add_option("--static-seconds", static_seconds,
                  "Length of the still start [s]; 0 = detect it")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
}

TrialReadOptions TrialInput::readOptions() const {
  TrialReadOptions opt;
  opt.acc_unit = parseAccUnit(acc_unit);
  opt.gyr_unit = parseGyrUnit(gyr_unit);
  opt.resample = resample;
  opt.time_tolerance = time_tolerance;
  return opt;
}

void addPairOptions(CLI::App* cmd, PairOptions& o) {
  cmd->add_option("--rate", o.rate_hz, "Paired files: common rate [Hz] (default: the lower one)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--clock-offset", o.clock_offset_s,
                  "Paired files: seconds added to sensor 2's time stamps (its clock's offset)")
      ->capture_default_str();
  cmd->add_option("--max-gap", o.max_gap,
                  "Paired files: dropouts of at most this many samples are interpolated")
      ->capture_default_str()
      ->check(CLI::Range(0, 1000));
}

ImuTrial TrialInput::load(TrialCheck* check) const {
  const TrialReadOptions opt = readOptions();
  TrialReadInfo info;
  ImuTrial trial;
  if (!imu1.empty() || !imu2.empty()) {
    if (imu1.empty() || imu2.empty() || !path.empty()) {
      throw InputError(imu1.empty() ? "--imu1" : "--imu2", 0, 0,
                       "give both --imu1 and --imu2 and no TRIAL, or a TRIAL alone");
    }
    PairResult pr = pairImus(readImuCsv(imu1, opt), readImuCsv(imu2, opt), pair);
    for (const auto& w : pr.warnings) spdlog::warn("{}", w);
    spdlog::info("paired {} and {}: clock offset {:.4f} s, {} + {} samples interpolated", imu1,
                 imu2, pr.clock_offset_s, pr.interpolated1, pr.interpolated2);
    if (pr.trials.size() != 1) {
      throw InputError(imu1, 0, 0,
                       "the pair splits into pieces at long dropouts; write them "
                       "with jointkin pair --split-at-gaps");
    }
    trial = std::move(pr.trials.front());
  } else {
    if (path.empty()) throw InputError("TRIAL", 0, 0, "no trial given (TRIAL or --imu1/--imu2)");
    trial = readTrialCsv(path, opt, &info);
  }
  TrialCheck c = checkTrial(trial, static_seconds, info);
  for (const auto& w : c.warnings) spdlog::warn("{}: {}", trial.source, w);
  spdlog::info("{}: {} samples at {:.4g} Hz ({:.1f} s)", trial.source, trial.size(), trial.rate_hz,
               trial.duration());
  if (check) *check = std::move(c);
  return trial;
}

}  // namespace jointkin::cli
