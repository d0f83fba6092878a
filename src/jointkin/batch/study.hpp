// jointkin: study folders for `jointkin batch`: finding the trials, naming
// their outputs, and the summary tables built from the per-trial reports.
#pragma once

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "jointkin/io/json_file.hpp"

namespace jointkin {

struct StudyTrial {
  std::filesystem::path csv;       ///< the trial (paired recordings: sensor 1's file)
  std::filesystem::path imu2;      ///< paired recordings: sensor 2's file; empty for a trial CSV
  std::filesystem::path ref;       ///< NAME_ref.csv beside it, or empty
  std::filesystem::path relative;  ///< csv relative to the study folder
  std::string subject;             ///< first folder below the study folder ("" at the top)
  std::string name;                ///< file stem (paired: the stem without the sensor tag)
  std::string problem;             ///< why it cannot run (e.g. no partner file), or empty
  /// A chain trial (acc_NAME_x ... per sensor, docs/chain.md): the sensors'
  /// names; its outputs are one angles file per joint, its summary one row
  /// per joint. Empty for two sensors.
  std::vector<std::string> chain;
};

/// Every trial below `study`: NAME.csv files whose header has the trial
/// columns, except reference, truth and jointkin output files, and nothing
/// inside `exclude` (the output folder). Sorted by path.
std::vector<StudyTrial> findStudyTrials(const std::filesystem::path& study,
                                        const std::filesystem::path& exclude = {});

/// Paired recordings below `study`: every file (any extension) whose name
/// contains `tag1` is sensor 1's; its partner is the name with `tag1`
/// replaced by `tag2` in the same folder (missing: the trial's `problem`).
/// The trial's name is the stem without the tag (and the separators left
/// around it), or the folder's name when nothing else is left; NAME_ref.csv
/// beside them is the reference. Nothing inside `exclude`. Sorted by path.
std::vector<StudyTrial> findStudyPairs(const std::filesystem::path& study, const std::string& tag1,
                                       const std::string& tag2,
                                       const std::filesystem::path& exclude = {});

/// Throws InputError (naming the files) when two recordings map to one
/// trial name (their outputs would overwrite each other) or one file serves
/// two trials (sensor 1 of one pair, sensor 2 of another).
void checkStudyTrials(const std::vector<StudyTrial>& trials);

/// Output paths of a trial under `out`, mirroring the study's folders.
struct TrialOutputs {
  std::filesystem::path angles, report, log, plots;
  /// What `-o` gets: the angles file, or for a chain trial the prefix of
  /// its files (PREFIX_PARENT-CHILD.csv per joint; `angles` is then
  /// PREFIX_orientations.csv).
  std::filesystem::path prefix;
};
TrialOutputs trialOutputs(const StudyTrial& t, const std::filesystem::path& out,
                          const std::string& method);

/// One summary row from a trial's report (status "ok"), or a failure; a
/// chain trial has one per joint.
struct SummaryRow {
  std::string subject, trial, method, status = "ok";
  std::string joint;  ///< a chain trial's joint ("parent-child"), else empty
  double samples = 0, duration_s = 0, wall_s = 0;
  double rmse_x = NAN, rmse_y = NAN, rmse_z = NAN, err_rms = NAN, err_max = NAN;
  /// With anatomical angles and gait cycles in the report: the cycle count,
  /// the flexion's range of motion and peak (means over the cycles) [deg].
  double gait_cycles = NAN, flexion_rom = NAN, flexion_peak = NAN;
};
std::vector<SummaryRow> summaryRows(const StudyTrial& t, const std::string& method,
                                    const Json& report);
/// A failed row: status "failed: why".
SummaryRow failedRow(const StudyTrial& t, const std::string& method, const std::string& why);
/// The rows of the report file at `report`; when it cannot be read, is not a
/// report of `method` (or, for a chain trial, names no joints), or is older
/// than the trial's inputs (stale), *why says so and the rows are not to be used.
std::vector<SummaryRow> reportRows(const StudyTrial& t, const std::string& method,
                                   const std::filesystem::path& report, std::string* why);

/// summary.csv and summary.md texts.
std::string summaryCsv(const std::vector<SummaryRow>& rows);
std::string summaryMarkdown(const std::vector<SummaryRow>& rows);

/// How a study is run.
struct StudyRunOptions {
  std::string method = "smooth";  ///< smooth | filter
  unsigned jobs = 1;              ///< trials at a time
  /// The smoother's threads per trial (its windows follow them, so they
  /// shape the result); 0: one when trials run in parallel, else its default.
  unsigned threads = 0;
  bool force = false;             ///< redo trials that are up to date
  bool plot = false;              ///< plots for trials with a reference
  /// Anatomical knee angles (and gait cycles) for every trial: the side
  /// ("left" / "right"; empty = none) and the standing pose ("" = still start).
  std::string side, calib_pose;
};

/// How one trial's run ended. The front end runs it (the CLI: a process of
/// its own, so a crash stays with its trial, with its log beside the outputs).
struct TrialRun {
  int status = 0;       ///< exit status (0: ok; 128 + signal when killed)
  std::string stopped;  ///< why the study was stopped before or during this trial, or empty
};

/// Whether a trial's outputs are up to date: newer than all its inputs and
/// a readable report of the method (then `row`, if given, is its row).
bool trialUpToDate(const StudyTrial& t, const TrialOutputs& to, const std::string& method,
                   std::vector<SummaryRow>* rows = nullptr);

/// Runs the study: every trial that is not up to date (or all, with force)
/// is handed to `run`, o.jobs at a time (a trial that cannot run gets a log
/// saying why, and a run that fails first loses the outputs of an earlier
/// one); `progress(done, failed, trial, row, up_to_date)` after each. The
/// rows are in the trials' order: from the report, or "failed: " with the
/// last line of the trial's log.
std::vector<SummaryRow> runStudy(
    const std::vector<StudyTrial>& trials, const std::filesystem::path& out,
    const StudyRunOptions& o,
    const std::function<TrialRun(const StudyTrial&, const TrialOutputs&)>& run,
    const std::function<void(std::size_t, std::size_t, const StudyTrial&, const SummaryRow&, bool)>&
        progress);

/// A trial's size for a scheduler: the data lines of its file (paired
/// recordings: the longer one's), header excluded; 0 when it cannot run.
std::size_t trialRows(const StudyTrial& t);

/// The rows from the reports already under `out` (`batch --summarize`); a
/// trial without a report: the last line of its log (as the run gave it),
/// else "no report".
std::vector<SummaryRow> summarizeStudy(const std::vector<StudyTrial>& trials,
                                       const std::filesystem::path& out, const std::string& method);

}  // namespace jointkin
