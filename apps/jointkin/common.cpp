#include "common.hpp"

#include <spdlog/spdlog.h>

namespace jointkin::cli {

void TrialInput::addOptions(CLI::App* app, bool trial_required) {
  auto* opt = app->add_option("trial", path,
                              "Trial CSV (docs/conventions.md): t, acc1_*, gyr1_*, acc2_*, gyr2_*");
  if (trial_required) opt->required();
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

ImuTrial TrialInput::load(TrialCheck* check) const {
  const TrialReadOptions opt = readOptions();
  TrialReadInfo info;
  ImuTrial trial = readTrialCsv(path, opt, &info);
  TrialCheck c = checkTrial(trial, static_seconds, info);
  for (const auto& w : c.warnings) spdlog::warn("{}: {}", path, w);
  spdlog::info("{}: {} samples at {:.4g} Hz ({:.1f} s)", path, trial.size(), trial.rate_hz,
               trial.duration());
  if (check) *check = std::move(c);
  return trial;
}

}  // namespace jointkin::cli
