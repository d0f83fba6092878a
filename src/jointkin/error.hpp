// jointkin: error types shared by the library.
//
// The library throws; only front ends choose exit codes (docs/conventions.md):
//   InputError      -> exit 2 (bad input or usage; names file, line, column)
//   EstimationError -> exit 1 (diverged, did not converge, not enough excitation)
//
// Messages speak of quantities, never of a front end's flags. An error may
// name the library setting that had a bad value or that would get past the
// problem (`setting()`); the CLI shows it as its flag, Python as a keyword.
#pragma once

#include <stdexcept>
#include <string>

namespace jointkin {

/// A setting of the library's options that bears on an error.
enum class Setting {
  None,
  AccUnit,             ///< TrialFormat::acc_unit
  GyrUnit,             ///< TrialFormat::gyr_unit
  StaticSeconds,       ///< the still start's length, StreamFilterOptions::static_s
  EulerSequence,       ///< the Euler sequence of the angle columns
  SensorGrade,         ///< SimulationOptions::grade
  Rate,                ///< a sampling rate
  Duration,            ///< SimulationOptions::duration_s
  Motion,              ///< SimulationOptions::motion
  ClockOffset,         ///< PairOptions::clock_offset_s
  Loss,                ///< a robust loss name
  MaxIterations,       ///< SmootherOptions::max_iterations
  JointCenterVectors,  ///< PipelineOptions::r1, r2 (given joint-centre vectors)
  MaxGap,              ///< PairOptions::max_gap
  SplitAtGaps,         ///< PairOptions::split_at_gaps
  SensorFiles,         ///< one file per sensor (a vendor export)
  Side,                ///< KneeCalibrationOptions::side
  CalibPose,           ///< KneeCalibrationOptions::pose
  MinHeadingExcitation,  ///< PipelineOptions::min_heading_excitation
  MaxHeadingSigma,     ///< PipelineOptions::max_heading_sigma_deg
  Knees,               ///< ChainKnee::joint (the joints given anatomical angles)
  Lowpass,             ///< DerivativeOptions::lowpass_hz
  BiasSegment,         ///< SmootherOptions::bias_segment_s
  CalibSeconds,        ///< StreamFilterOptions::calib_s
  AnyPose,             ///< KneeCalibrationOptions::require_upright false
  AccLag,              ///< PipelineOptions::acc_lag_s (given accelerometer lags)
  Resample,            ///< TrialFormat::resample (the last: front ends iterate up to it)
};

/// The setting's name in the library ("gyr_unit", "r1,r2", ...).
inline const char* settingName(Setting s) {
  switch (s) {
    case Setting::None: return "";
    case Setting::AccUnit: return "acc_unit";
    case Setting::GyrUnit: return "gyr_unit";
    case Setting::StaticSeconds: return "static_s";
    case Setting::EulerSequence: return "euler";
    case Setting::SensorGrade: return "grade";
    case Setting::Rate: return "rate_hz";
    case Setting::Duration: return "duration_s";
    case Setting::Motion: return "motion";
    case Setting::ClockOffset: return "clock_offset_s";
    case Setting::Loss: return "loss";
    case Setting::MaxIterations: return "max_iterations";
    case Setting::JointCenterVectors: return "r1,r2";
    case Setting::MaxGap: return "max_gap";
    case Setting::SplitAtGaps: return "split_at_gaps";
    case Setting::SensorFiles: return "imu1,imu2";
    case Setting::Side: return "side";
    case Setting::Knees: return "knees";
    case Setting::CalibPose: return "calib_pose";
    case Setting::MinHeadingExcitation: return "min_heading_excitation";
    case Setting::MaxHeadingSigma: return "max_heading_sigma_deg";
    case Setting::Lowpass: return "lowpass";
    case Setting::BiasSegment: return "bias_segment_s";
    case Setting::CalibSeconds: return "calib_s";
    case Setting::AnyPose: return "any_pose";
    case Setting::AccLag: return "acc_lag_s";
    case Setting::Resample: return "resample";
  }
  return "";
}

/// Base of all jointkin errors.
class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& what, Setting setting = Setting::None,
                 std::string setting_value = "")
      : std::runtime_error(what), setting_(setting), setting_value_(std::move(setting_value)) {}

  /// The setting that had a bad value (badSetting()) or would get past the
  /// problem, with the value to try ("" when there is none to suggest).
  Setting setting() const { return setting_; }
  const std::string& settingValue() const { return setting_value_; }

 private:
  Setting setting_;
  std::string setting_value_;
};

/// Bad input: carries where in which file the problem is.
/// `line` and `column` are 1-based; 0 means "not applicable".
/// what() is one line: "FILE:LINE:COLUMN: message" (compiler style), with the
/// parts that are 0 left out.
class InputError : public Error {
 public:
  InputError(std::string file, long line, long column, const std::string& message,
             Setting setting = Setting::None, std::string setting_value = "")
      : Error(format(file, line, column, message), setting, std::move(setting_value)),
        file_(std::move(file)),
        line_(line),
        column_(column),
        message_(message) {}

  const std::string& file() const { return file_; }
  long line() const { return line_; }
  long column() const { return column_; }
  /// The message without the location prefix.
  const std::string& message() const { return message_; }

  /// A bad value of `setting` (not of a file): where() is the setting's name.
  static InputError badSetting(Setting setting, const std::string& message) {
    return InputError(settingName(setting), 0, 0, message, setting);
  }
  bool isBadSetting() const {
    return setting() != Setting::None && line_ == 0 && file_ == settingName(setting());
  }

 private:
  static std::string format(const std::string& file, long line, long column,
                            const std::string& message) {
    std::string s = file.empty() ? std::string("<input>") : file;
    if (line > 0) s += ":" + std::to_string(line);
    if (line > 0 && column > 0) s += ":" + std::to_string(column);
    return s + ": " + message;
  }
  std::string file_;
  long line_;
  long column_;
  std::string message_;
};

/// The estimation could not produce a trustworthy result.
class EstimationError : public Error {
 public:
  using Error::Error;
  /// The message without its advice (the part after the first ';'), for
  /// a caller that recovers and reports why.
  std::string withoutAdvice() const {
    const std::string m = what();
    return m.substr(0, m.find(';'));
  }
};

/// The caller asked the computation to stop (interruptRequested(): Python's
/// Ctrl-C); nothing was produced.
class Interrupted : public Error {
 public:
  Interrupted() : Error("interrupted") {}
};

}  // namespace jointkin
