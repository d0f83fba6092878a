// jointkin CLI: options and helpers shared by the subcommands.
#pragma once

#include <CLI/CLI.hpp>
#include <atomic>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "jointkin/estimation/joint_center.hpp"
#include "jointkin/evaluation/evaluate.hpp"
#include "jointkin/io/angles_csv.hpp"
#include "jointkin/pairing/pair.hpp"
#include "jointkin/io/trial_csv.hpp"
#include "jointkin/model/trial_check.hpp"

namespace jointkin::cli {

/// How a subcommand gets its trial: TRIAL.csv plus unit and timing options.
struct TrialInput {
  std::string path;
  std::string imu1, imu2;  ///< per-sensor files instead of TRIAL
  PairOptions pair;
  std::string acc_unit;  // "" = m/s2 (a vendor export: its documented unit)
  std::string gyr_unit;  // "" = rad/s (a vendor export: its documented unit)
  bool resample = false;
  double time_tolerance = 0.25;
  double static_seconds = 0.0;

  /// `trial_required` false: TRIAL may be left out (filter --online).
  void addOptions(CLI::App* app, bool trial_required = true);
  TrialReadOptions readOptions() const;
  /// Reads, validates and checks; logs the warnings. Throws InputError.
  /// With --imu1/--imu2, `pairing` (if given) gets the files and pairJson().
  ImuTrial load(TrialCheck* check = nullptr, Json* pairing = nullptr) const;
};

/// A subcommand: registers itself and returns the function that runs it.
/// CLI11's NonNegativeNumber and PositiveNumber with "nan" refused too (a
/// NaN fails none of their comparisons, so they let it through: "--align-window
/// nan" ran). Same help text.
extern const CLI::Validator kNonNegative, kPositive;
/// CLI::Range(lo, hi) with "nan" refused too (a NaN passes Range's comparisons).
CLI::Validator rangeWithoutNan(double lo, double hi);

using Runner = std::function<int()>;
Runner addInfoCommand(CLI::App& app);
Runner addSimulateCommand(CLI::App& app);
Runner addJointCenterCommand(CLI::App& app);
Runner addSmoothCommand(CLI::App& app);
Runner addFilterCommand(CLI::App& app);
Runner addEvaluateCommand(CLI::App& app);
Runner addCyclesCommand(CLI::App& app);
Runner addBatchCommand(CLI::App& app);
Runner addPairCommand(CLI::App& app);

/// --rate, --max-gap (pair, and every command with --imu1/--imu2).
void addPairOptions(CLI::App* cmd, PairOptions& options);
/// Throws InputError naming the file when two of `files` are one file.
void checkDistinctInputs(const std::vector<std::string>& files, const std::string& flag);
/// Reads and pairs two per-sensor files (any format), logging what it found.
PairResult pairFiles(const std::string& imu1, const std::string& imu2, const TrialReadOptions& read,
                     const PairOptions& pair);
/// The pairing facts for reports (`pair --report`, "pairing" in smooth/filter reports).
/// --acc-unit, --gyr-unit into `in` ("" = the format's own unit).
void addUnitOptions(CLI::App* app, TrialInput& in);

/// --no-align, --max-shift (evaluate, and smooth/filter with --ref).
void addEvaluationOptions(CLI::App* cmd, EvaluationOptions& options);
/// Logs an evaluation's summary and its glitches (`what` follows the
/// reference's name, e.g. " (joint a-b)"); the metrics JSON with `reference`.
/// `with_trial`: the glitches were looked for (no advice to give the trial).
Json evaluationReport(const Evaluation& e, const EulerSequence& euler, const std::string& ref_path,
                      const std::string& what, bool with_trial);
/// Scores the table against `ref` (read from ref_path), logs a summary; the metrics JSON.
/// With a plot folder, also the evaluation CSV and PNGs named after `name`.
/// With a Markdown path, also the Markdown report.
/// With the trial the angles came from, the reference's glitches
/// (findReferenceGlitches) are found and, unless the options keep them,
/// left out; the JSON's `reference_glitches` says which.
Json runEvaluation(const AnglesTable& table, const Reference& ref, const std::string& ref_path,
                   const EvaluationOptions& options, const std::string& plot_dir = "",
                   const std::string& name = "", const std::string& markdown = "",
                   const ImuTrial* trial = nullptr);
/// The plot script's path (share/jointkin/plot.py beside the binary's
/// folder, then $JOINTKIN_PLOT_SCRIPT); throws InputError when missing.
std::string plotScript();
/// Creates `dir`, writes `text` to DIR/FILE and runs the plot script on it
/// (its PNGs named after `name`); the data file's path. Throws InputError
/// (no folder, no script) or EstimationError (the script failed).
std::string plotData(const std::string& dir, const std::string& file, const std::string& text,
                     const std::string& name);
/// Runs the plot script on a file already written (an angles CSV: NAME.png
/// of its angles), the PNG into `dir` (created); throws as plotData.
void plotFile(const std::string& dir, const std::string& data, const std::string& name);
/// --calib-pose START:END [s] (smooth, filter, batch); nullopt for "".
/// Throws InputError naming the option for anything else.
std::optional<std::pair<double, double>> parseCalibPose(const std::string& value);
/// The angles CSV must have the anatomical columns; InputError naming it otherwise.
void requireAnatomicalColumns(const AnglesTable& table, const std::string& path);
/// Writes NAME_evaluation.csv into `dir` and runs the plot script on it.
Json plotEvaluation(const Evaluation& e, const EulerSequence& euler, const std::string& dir,
                           const std::string& name);

/// The joint-centre tuning options (--jc-*), shared by joint-center, smooth, filter.
void addJointCenterOptions(CLI::App* cmd, JointCenterOptions& options);
/// --lowpass (angular acceleration), shared by joint-center, smooth, filter.
void addDerivativeOptions(CLI::App* cmd, DerivativeOptions& options);
/// Estimates r1, r2 for a loaded trial and logs the outcome.
JointCenterResult runJointCenter(const ImuTrial& trial, const TrialCheck& check,
                                 const JointCenterOptions& options,
                                 const DerivativeOptions& derivative);

/// Refuses (InputError) an output that is one of the inputs (same device and
/// inode: also through links) or the same file as another output. `outputs`
/// are (option, path) pairs; empty paths and "-" are skipped.
void checkOutputs(const std::vector<std::pair<std::string, std::string>>& outputs,
                  const std::vector<std::string>& inputs);

/// The running binary's path (/proc/self/exe); empty when it cannot be read.
std::filesystem::path selfExe();

/// How a child process ended: its exit status, or the signal that ended it.
struct ProcessStatus {
  int exit_code = 0;  ///< valid when signal == 0
  int signal = 0;
  bool ok() const { return signal == 0 && exit_code == 0; }
};
/// Runs argv[0] (a path) with these arguments, no shell involved (names may
/// hold any character). Its stdout and stderr go to `output` (created or
/// truncated), or to this process's stderr when empty. `pid_out`, if given,
/// receives the child's pid while it runs (0 again after). Throws
/// InputError when it cannot be started.
ProcessStatus runProcess(const std::vector<std::string>& argv, const std::string& output = "",
                         std::atomic<int>* pid_out = nullptr);

}  // namespace jointkin::cli
