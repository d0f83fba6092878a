#include "common.hpp"

#include <spawn.h>
#include <spdlog/spdlog.h>
#include <sys/wait.h>
#include <unistd.h>
#include <fcntl.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <map>

#include "jointkin/error.hpp"
#include "jointkin/pairing/clock_offset.hpp"
#include "jointkin/io/text_file.hpp"

namespace jointkin::cli {

namespace {

/// `base` with "nan" (any case, signed) refused before it is asked.
CLI::Validator withoutNan(const CLI::Validator& base) {
  return CLI::Validator(
      [base](std::string& v) {
        double x = 0.0;
        if (parseDouble(v.data(), v.data() + v.size(), x) && std::isnan(x)) {
          return "'" + v + "' is not a number";
        }
        return base(v);
      },
      base.get_description());
}

}  // namespace

const CLI::Validator kNonNegative = withoutNan(CLI::NonNegativeNumber);
const CLI::Validator kPositive = withoutNan(CLI::PositiveNumber);
CLI::Validator rangeWithoutNan(double lo, double hi) { return withoutNan(CLI::Range(lo, hi)); }

void TrialInput::addOptions(CLI::App* app, bool trial_required) {
  app->add_option("trial", path,
                  "Trial CSV (docs/conventions.md): t, acc1_*, gyr1_*, acc2_*, gyr2_*" +
                      std::string(trial_required ? " (or --imu1/--imu2)" : ""));
  app->add_option("--imu1", imu1,
                  "Instead of TRIAL: sensor 1's own CSV (t, acc_x..., gyr_x...; proximal)");
  app->add_option("--imu2", imu2, "Instead of TRIAL: sensor 2's own CSV (distal)");
  addPairOptions(app, pair);
  addUnitOptions(app, *this);
  app->add_flag("--resample", resample,
                "Interpolate gaps and irregular steps onto a uniform grid instead of failing");
  app->add_option("--time-tolerance", time_tolerance,
                  "Allowed deviation of a time step from the median step, as a fraction")
      ->capture_default_str()
      ->check(CLI::Range(0.01, 0.9));
  app->add_option("--static-seconds", static_seconds,
                  "Length of the still start [s]; 0 = detect it")
      ->capture_default_str()
      ->check(kNonNegative);
}

TrialReadOptions TrialInput::readOptions() const {
  TrialReadOptions opt;
  opt.acc_unit_given = !acc_unit.empty();
  opt.gyr_unit_given = !gyr_unit.empty();
  if (opt.acc_unit_given) opt.acc_unit = parseAccUnit(acc_unit);
  if (opt.gyr_unit_given) opt.gyr_unit = parseGyrUnit(gyr_unit);
  opt.resample = resample;
  opt.time_tolerance = time_tolerance;
  return opt;
}

void addUnitOptions(CLI::App* app, TrialInput& in) {
  app->add_option("--acc-unit", in.acc_unit,
                  "Accelerometer unit in the file(s): m/s2 or g (default m/s2; vendor exports: "
                  "their documented unit)");
  app->add_option("--gyr-unit", in.gyr_unit,
                  "Gyroscope unit in the file(s): rad/s or deg/s (default rad/s; vendor exports: "
                  "their documented unit, e.g. deg/s for Movella DOT)");
}

void addPairOptions(CLI::App* cmd, PairOptions& o) {
  const std::map<std::string, PairBy> by{
      {"auto", PairBy::Auto}, {"time", PairBy::Time}, {"counter", PairBy::Counter}};
  cmd->add_option("--pair-by", o.pair_by,
                  "Paired files: match samples by 'time' stamps, packet 'counter', or 'auto' "
                  "(counter for two MT Manager exports of one recording, else time)")
      ->transform(CLI::CheckedTransformer(by, CLI::ignore_case))
      ->default_str("auto");
  cmd->add_option("--rate", o.rate_hz,
                  "Paired files: common rate [Hz], 1 Hz to 10 kHz (default: the lower one)")
      ->check(rangeWithoutNan(1.0, 10000.0));
  o.offset_mode = OffsetMode::Auto;
  cmd->add_option_function<std::string>(
         "--clock-offset",
         [&o](const std::string& v) {
           if (v == "auto") {
             o.offset_mode = OffsetMode::Auto;
           } else if (v == "estimate") {
             o.offset_mode = OffsetMode::Estimate;
           } else {
             double x = 0.0;
             if (!parseDouble(v.data(), v.data() + v.size(), x) || !std::isfinite(x)) {
               throw CLI::ValidationError("--clock-offset",
                                          "'" + v + "': use auto, estimate or seconds");
             }
             o.offset_mode = OffsetMode::Given;
             o.clock_offset_s = x;
           }
         },
         "Paired files: seconds added to sensor 2's time stamps; 'estimate' (from the "
         "joint-centre constraint); 'auto': estimated, but files that overlap in time keep 0 "
         "unless the estimate differs by more than 1.5 samples")
      ->default_str("auto");
  cmd->add_flag("!--no-clock-drift", o.clock_drift,
                "Paired files: keep the estimated clock offset constant (by default it is "
                "estimated again at the end and a clock that runs at another rate is corrected)");
  cmd->add_option("--max-offset", o.max_offset_s,
                  "Paired files: the estimate searches +- this many seconds [s]")
      ->capture_default_str()
      ->check(kPositive);
  cmd->add_option("--max-gap", o.max_gap,
                  "Paired files: dropouts of at most this many samples are interpolated")
      ->capture_default_str()
      ->check(CLI::Range(0, 1000));
}

namespace {

/// True when both name the same existing file (device and inode).
bool sameFile(const std::string& a, const std::string& b) {
  if (a.empty() || b.empty() || a == "-" || b == "-") return false;
  std::error_code ec;
  return std::filesystem::equivalent(a, b, ec) && !ec;
}

}  // namespace

void checkDistinctInputs(const std::vector<std::string>& files, const std::string& flag) {
  for (std::size_t i = 0; i < files.size(); ++i) {
    for (std::size_t j = 0; j < i; ++j) {
      if (files[i] == files[j] || sameFile(files[i], files[j])) {
        throw InputError(files[i], 0, 0, flag + " names this file twice (also as " + files[j] + ")");
      }
    }
  }
}

PairResult pairFiles(const std::string& imu1, const std::string& imu2, const TrialReadOptions& read,
                     const PairOptions& pair) {
  if (sameFile(imu1, imu2)) {
    throw InputError(imu2, 0, 0, "--imu2 is the same file as --imu1 (" + imu1 + ")");
  }
  const SingleImu a = readImuFile(imu1, read), b = readImuFile(imu2, read);
  for (const SingleImu* s : {&a, &b}) {
    spdlog::info("{}: {}, {} samples at {:.4g} Hz (time from {})", s->source, formatName(s->format),
                 s->size(), s->rate_hz, s->time_source);
  }
  PairResult pr = pairRecordings(a, b, pair);
  for (const auto& w : pr.warnings) spdlog::warn("{}", w);
  const ClockOffsetCheck& c = pr.offset_check;
  if (c.estimated) {
    spdlog::info("clock offset estimate {:.4f} s (residual {:.3f} m/s^2, sharpness {:.2f}){}",
                 c.estimate_s, c.residual, c.sharpness,
                 c.applied    ? ", applied"
                 : c.reliable ? ", not applied: within 1.5 samples of one clock"
                              : ", not distinct: not applied");
  }
  if (pr.drift.end.estimated) {
    spdlog::info("clock offset at the end {:.4f} s (sharpness {:.2f}): {}", pr.drift.end.estimate_s,
                 pr.drift.end.sharpness,
                 pr.drift.rate != 0.0 ? "sensor 2's clock rate corrected by " +
                                            shortNumber(pr.drift.rate * 1e6) + " ppm"
                                      : std::string("no drift to correct"));
  }
  spdlog::info("paired by {}: clock offset {:.4f} s, {} + {} samples interpolated", pr.paired_by,
               pr.clock_offset_s, pr.interpolated1, pr.interpolated2);
  return pr;
}


ImuTrial TrialInput::load(TrialCheck* check, Json* pairing) const {
  const TrialReadOptions opt = readOptions();
  TrialReadInfo info;
  ImuTrial trial;
  if (!imu1.empty() || !imu2.empty()) {
    if (imu1.empty() || imu2.empty() || !path.empty()) {
      throw InputError(imu1.empty() ? "--imu1" : "--imu2", 0, 0,
                       "give both --imu1 and --imu2 and no TRIAL, or a TRIAL alone");
    }
    PairResult pr = pairFiles(imu1, imu2, opt, pair);
    if (pairing) *pairing = pairJson(pr, imu1, imu2);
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

namespace {

/// The path made absolute and normal, symlinks in its existing part resolved:
/// "./a.csv", "a.csv" and "d/../a.csv" are one name.
std::string resolvedPath(const std::string& p) {
  std::error_code ec;
  std::filesystem::path r = std::filesystem::weakly_canonical(std::filesystem::absolute(p, ec), ec);
  return ec ? std::filesystem::path(p).lexically_normal().string() : r.string();
}

bool sameName(const std::string& a, const std::string& b) {
  if (a.empty() || b.empty() || a == "-" || b == "-") return false;
  return a == b || resolvedPath(a) == resolvedPath(b) || sameFile(a, b);
}

}  // namespace

void checkOutputs(const std::vector<std::pair<std::string, std::string>>& outputs,
                  const std::vector<std::string>& inputs) {
  namespace fs = std::filesystem;
  for (std::size_t i = 0; i < outputs.size(); ++i) {
    const auto& [what, path] = outputs[i];
    if (path.empty() || path == "-") continue;
    if (path.size() >= 4096) {
      throw InputError(path.substr(0, 60) + "...", 0, 0, what + ": the path is longer than 4095 bytes (PATH_MAX)");
    }
    std::error_code ec;
    if (fs::is_directory(path, ec)) {
      throw InputError(path, 0, 0, what + " is a folder; give a file name");
    }
    const fs::path p = path;
    if (p.filename().string().size() > 255) {
      throw InputError(path, 0, 0, what + ": the file name is longer than 255 bytes (NAME_MAX)");
    }
    const fs::path dir = p.has_parent_path() ? p.parent_path() : fs::path(".");
    const fs::file_status ds = fs::status(dir, ec);
    if (!fs::exists(ds)) {
      throw InputError(path, 0, 0, what + ": the folder " + dir.string() + " does not exist");
    }
    if (!fs::is_directory(ds)) {
      throw InputError(path, 0, 0, what + ": " + dir.string() + " is not a folder");
    }
    if (::access(dir.c_str(), W_OK | X_OK) != 0 && !fs::exists(p, ec)) {
      throw InputError(path, 0, 0, what + ": the folder " + dir.string() + " is not writable");
    }
    for (const std::string& input : inputs) {
      if (sameName(input, path)) {
        throw InputError(path, 0, 0,
                         what + " is the input file " + input + ": refusing to overwrite it");
      }
    }
    for (std::size_t j = 0; j < i; ++j) {
      if (sameName(outputs[j].second, path)) {
        throw InputError(path, 0, 0, what + " and " + outputs[j].first + " name one file");
      }
    }
  }
}

std::filesystem::path selfExe() {
  std::error_code ec;
  const std::filesystem::path p = std::filesystem::read_symlink("/proc/self/exe", ec);
  return ec ? std::filesystem::path() : p;
}

ProcessStatus runProcess(const std::vector<std::string>& argv, const std::string& output,
                         std::atomic<int>* pid_out) {
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  if (!output.empty()) {
    posix_spawn_file_actions_addopen(&fa, STDOUT_FILENO, output.c_str(),
                                     O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_adddup2(&fa, STDOUT_FILENO, STDERR_FILENO);
  } else {
    posix_spawn_file_actions_adddup2(&fa, STDERR_FILENO, STDOUT_FILENO);
  }
  pid_t pid = 0;
  const int rc = posix_spawn(&pid, args[0], &fa, nullptr, args.data(), ::environ);
  posix_spawn_file_actions_destroy(&fa);
  if (rc != 0) {
    throw InputError(argv[0], 0, 0, std::string("cannot run: ") + std::strerror(rc));
  }
  if (pid_out) pid_out->store(pid);
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  if (pid_out) pid_out->store(0);
  ProcessStatus ps;
  if (WIFSIGNALED(status)) {
    ps.signal = WTERMSIG(status);
  } else {
    ps.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 1;
    // The child's own exit after a signal (128 + n) counts as that signal.
    if (ps.exit_code > 128 && ps.exit_code <= 128 + 64) ps.signal = ps.exit_code - 128;
  }
  return ps;
}

/// --calib-pose START:END [s].
std::optional<std::pair<double, double>> parseCalibPose(const std::string& v) {
  if (v.empty()) return std::nullopt;
  const auto colon = v.find(':');
  double a = 0, b = 0;
  if (colon == std::string::npos || !parseDouble(v.data(), v.data() + colon, a) ||
      !parseDouble(v.data() + colon + 1, v.data() + v.size(), b) || !std::isfinite(a) ||
      !std::isfinite(b) || !(a < b)) {  // (times may be negative: a trial's own clock)
    throw InputError("--calib-pose", 0, 0,
                     "'" + v + "': give START:END in seconds of the trial's time, START < END");
  }
  return std::make_pair(a, b);
}

}  // namespace jointkin::cli
