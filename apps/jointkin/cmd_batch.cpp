// jointkin batch STUDY_DIR: every trial of a study, in parallel, with a
// summary. Each trial runs as its own `jointkin smooth|filter` process (a
// failure or crash stays with its trial, with a log beside its outputs).
#include <spdlog/spdlog.h>
#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <thread>

#include "common.hpp"
#include "jointkin/batch/study.hpp"
#include "jointkin/error.hpp"
#include "jointkin/io/output_file.hpp"

namespace jointkin::cli {

namespace {

namespace fs = std::filesystem;

// Ctrl-C / SIGTERM during a batch: no new trial starts, the running ones are
// stopped (they remove their temporary files), the summary of what ran is
// written and the batch exits 128 + the signal.
std::atomic<int> g_stop_signal{0};
constexpr int kMaxJobs = 256;
std::atomic<int> g_children[kMaxJobs];

extern "C" void onBatchSignal(int sig) {
  g_stop_signal.store(sig);
  for (auto& c : g_children) {
    const int pid = c.load();
    if (pid > 0) ::kill(pid, sig);  // a terminal's Ctrl-C reaches them anyway
  }
}

/// The command line that runs one trial: `exe -q METHOD ...` with its
/// outputs, reference and plots (one Ceres thread each when trials run in
/// parallel).
std::vector<std::string> trialCommand(const std::string& exe, const StudyTrial& t,
                                      const TrialOutputs& to, const StudyRunOptions& o) {
  std::vector<std::string> argv = {exe, "-q", o.method};
  if (t.imu2.empty()) {
    argv.push_back(t.csv.string());
  } else {
    argv.insert(argv.end(), {"--imu1", t.csv.string(), "--imu2", t.imu2.string()});
  }
  argv.insert(argv.end(), {"-o", to.prefix.string(), "--report", to.report.string()});
  if (!t.ref.empty()) {  // (a chain's: one body per sensor, each joint scored)
    argv.insert(argv.end(), {"--ref", t.ref.string()});
    if (o.plot) argv.insert(argv.end(), {"--plot", to.plots.string()});
  }
  if (o.method == "smooth" && (o.threads > 0 || o.jobs > 1)) {
    argv.insert(argv.end(), {"--threads", std::to_string(o.threads > 0 ? o.threads : 1)});
  }
  if (!o.side.empty()) {
    argv.insert(argv.end(), {"--anatomical", "--side", o.side, "--gait"});
    if (!o.calib_pose.empty()) argv.insert(argv.end(), {"--calib-pose", o.calib_pose});
  }
  return argv;
}

/// One trial as its own process (a crash stays with its trial); a signal to
/// the batch reaches it through its pid slot.
TrialRun runTrialProcess(const std::vector<std::string>& argv, const TrialOutputs& to) {
  TrialRun r;
  auto interrupted = [] {
    return "interrupted (signal " + std::to_string(g_stop_signal.load()) + ")";
  };
  if (g_stop_signal.load()) {
    r.stopped = interrupted();
    return r;
  }
  std::atomic<int>* slot = nullptr;  // a free pid slot for the signal handler
  for (auto& c : g_children) {
    int expected = 0;
    if (c.compare_exchange_strong(expected, -1)) {
      slot = &c;
      break;
    }
  }
  const ProcessStatus ps = runProcess(argv, to.log.string(), slot);  // frees the slot
  r.status = ps.signal ? 128 + ps.signal : ps.exit_code;
  if (ps.signal != 0 && g_stop_signal.load() != 0) r.stopped = interrupted();
  return r;
}

/// Stops starting trials and stops the running ones on SIGINT, SIGTERM, SIGHUP.
void installBatchSignals() {
  for (auto& c : g_children) c.store(0);
  for (int sig : {SIGINT, SIGTERM, SIGHUP}) {
    struct sigaction sa {};
    sa.sa_handler = onBatchSignal;
    sigemptyset(&sa.sa_mask);
    ::sigaction(sig, &sa, nullptr);
  }
}

}  // namespace

Runner addBatchCommand(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "batch",
      "Run smooth or filter on every trial below a study folder (NAME.csv of two sensors, with "
      "NAME_ref.csv when present, or of a chain: a summary row per joint), in parallel, "
      "mirroring the folders in the output, with summary.csv/summary.md");
  struct Opts {
    std::string study, out, method = "smooth", summarize, tag1, tag2, trial;
    unsigned jobs = std::max(1u, std::thread::hardware_concurrency());
    unsigned threads = 0;
    bool force = false, list = false, plot = false, anatomical = false, pending = false,
         sizes = false;
    std::string side, calib_pose;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("study", o->study, "Study folder (subject folders with trial CSVs)")->required();
  cmd->add_option("--method", o->method, "smooth | filter")
      ->capture_default_str()
      ->check(CLI::IsMember({"smooth", "filter"}));
  cmd->add_option("-o,--output", o->out, "Output folder (default: STUDY/jointkin_METHOD)");
  cmd->add_option("--jobs,-j", o->jobs, "Trials at a time")
      ->capture_default_str()
      ->check(CLI::Range(1u, 256u));
  cmd->add_option("--threads", o->threads,
                  "The smoother's threads per trial (its windows follow them, and so do its last "
                  "digits; default: 1 when trials run in parallel, else all cores; a Slurm task: "
                  "its CPUs)")
      ->check(CLI::Range(1u, 256u));
  cmd->add_option("--imu1-tag", o->tag1,
                  "Paired recordings instead of trial CSVs: files whose name contains this are "
                  "sensor 1's (e.g. thigh); with --imu2-tag");
  cmd->add_option("--imu2-tag", o->tag2,
                  "Sensor 2's partner: the same name with the sensor-1 tag replaced by this (e.g. "
                  "shank)");
  cmd->add_flag("--force", o->force, "Redo trials whose outputs are newer than their inputs");
  cmd->add_flag("--plot", o->plot, "Plots for trials with a reference");
  cmd->add_flag("--list", o->list, "Only print the trials, one per line");
  cmd->add_flag("--pending", o->pending,
                "With --list: only the trials a run would do (no report of the method in the "
                "output folder, or one older than the trial's files; all with --force)");
  cmd->add_flag("--sizes", o->sizes,
                "With --list: each line also gets, after a tab, the trial's data lines (paired: "
                "the longer file's) and its sensors (for a scheduler's memory request)");
  cmd->add_option("--trial", o->trial,
                  "Run only this trial of the study (its file as --list prints it; paired: "
                  "sensor 1's), as the whole batch would, and write no summary (a scheduler's "
                  "task: scripts/slurm_array.sh)");
  cmd->add_flag("--anatomical", o->anatomical,
                "Anatomical knee angles and gait cycles for every trial (needs --side; a chain "
                "trial: every knee's); the summary gets the cycle count and the flexion's range "
                "and peak (a chain: on its knees' rows)");
  cmd->add_option("--side", o->side, "With --anatomical: left or right knee")
      ->check(CLI::IsMember({"left", "right"}));
  cmd->add_option("--calib-pose", o->calib_pose,
                  "With --anatomical: START:END [s] of the standing pose in every trial");
  cmd->add_option("--summarize", o->summarize,
                  "Only rebuild summary.csv/summary.md from the per-trial reports in this folder");
  return [o]() {
    const fs::path study(o->study);
    if (!fs::is_directory(study)) throw InputError(o->study, 0, 0, "not a folder");
    const fs::path out = !o->summarize.empty() ? fs::path(o->summarize)
                         : o->out.empty()      ? study / ("jointkin_" + o->method)
                                               : fs::path(o->out);
    if (o->tag1.empty() != o->tag2.empty() || (!o->tag1.empty() && o->tag1 == o->tag2)) {
      throw InputError("--imu1-tag", 0, 0, "give two different tags, --imu1-tag and --imu2-tag");
    }
    if (o->anatomical && o->side.empty()) {
      throw InputError("--side", 0, 0, "--anatomical needs --side left or right");
    }
    if (!o->anatomical && (!o->side.empty() || !o->calib_pose.empty())) {
      throw InputError(o->side.empty() ? "--calib-pose" : "--side", 0, 0, "needs --anatomical");
    }
    parseCalibPose(o->calib_pose);  // a bad value fails here, not in every trial
    if ((o->pending || o->sizes) && !o->list) {
      throw InputError(o->pending ? "--pending" : "--sizes", 0, 0, "needs --list");
    }
    if (!o->trial.empty() && (o->list || !o->summarize.empty())) {
      throw InputError("--trial", 0, 0, o->list ? "not with --list" : "not with --summarize");
    }
    const bool paired = !o->tag1.empty();
    auto trials =
        paired ? findStudyPairs(study, o->tag1, o->tag2, out) : findStudyTrials(study, out);
    checkStudyTrials(trials);  // before anything runs
    if (!o->trial.empty()) {
      // One trial, found by its file (the same file however the path is spelt).
      std::error_code ec;
      const fs::path want = fs::weakly_canonical(fs::path(o->trial), ec);
      std::vector<StudyTrial> one;
      for (auto& t : trials) {
        std::error_code e2;
        if (!ec && fs::weakly_canonical(t.csv, e2) == want && !e2) one.push_back(std::move(t));
      }
      if (one.empty()) {
        throw InputError(o->trial, 0, 0,
                         "--trial: not a trial of the study " + o->study + " (see --list)");
      }
      trials = std::move(one);
    }
    if (o->list) {
      for (const auto& t : trials) {
        if (o->pending && !o->force && trialUpToDate(t, trialOutputs(t, out, o->method), o->method)) {
          continue;
        }
        const std::string size =
            o->sizes ? "\t" + std::to_string(trialRows(t)) + "\t" +
                           std::to_string(t.chain.empty() ? 2 : t.chain.size())
                     : std::string();
        // A trial that cannot run says why (a missing partner, not a trial).
        const std::string why = t.problem.empty() ? "" : "\t(" + t.problem + ")";
        if (paired) {  // sensor 1, sensor 2, the trial's name with its sub-folder
          std::printf("%s\t%s\t%s%s%s\n", t.csv.string().c_str(), t.imu2.string().c_str(),
                      (t.relative.parent_path() / t.name).string().c_str(), size.c_str(),
                      why.c_str());
        } else {
          std::printf("%s%s%s\n", t.csv.string().c_str(), size.c_str(), why.c_str());
        }
      }
      std::fflush(stdout);
      return 0;
    }
    if (trials.empty()) {
      throw InputError(o->study, 0, 0,
                       paired ? "no file with '" + o->tag1 + "' in its name below this folder"
                              : std::string("no trial CSV below this folder"));
    }
    if (o->summarize.empty()) {
      // The output folder made and writable before any trial runs.
      std::error_code ec;
      fs::create_directories(out, ec);
      if (ec || !fs::is_directory(out) || ::access(out.c_str(), W_OK | X_OK) != 0) {
        throw InputError(out.string(), 0, 0,
                         "-o: cannot write the output folder: " +
                             (ec ? ec.message() : std::string(std::strerror(errno ? errno : ENOTDIR))));
      }
    }
    std::vector<SummaryRow> rows;
    if (o->summarize.empty()) {
      const std::filesystem::path self = selfExe();
      const std::string exe = self.empty() ? std::string("jointkin") : self.string();
      StudyRunOptions ro;
      ro.method = o->method;
      ro.jobs = std::min<unsigned>(std::min<unsigned>(o->jobs, kMaxJobs),
                                   static_cast<unsigned>(trials.size()));
      ro.threads = o->threads;
      ro.force = o->force;
      ro.plot = o->plot;
      if (o->anatomical) {
        ro.side = o->side;
        ro.calib_pose = o->calib_pose;
      }
      installBatchSignals();
      auto run = [&](const StudyTrial& t, const TrialOutputs& to) {
        return runTrialProcess(trialCommand(exe, t, to, ro), to);
      };
      const bool tty = isatty(STDERR_FILENO);
      std::mutex io;
      auto progress = [&](std::size_t d, std::size_t failed, const StudyTrial& t,
                          const SummaryRow& row, bool fresh) {
        std::lock_guard<std::mutex> lock(io);
        if (tty) {
          const int w = 30, fill = static_cast<int>(w * d / trials.size());
          std::fprintf(stderr, "\r[%s%s] %zu/%zu trials (%zu failed)%s",
                       std::string(static_cast<std::size_t>(fill), '#').c_str(),
                       std::string(static_cast<std::size_t>(w - fill), ' ').c_str(), d,
                       trials.size(), failed, d == trials.size() ? "\n" : "");
        } else {
          spdlog::info("batch: {}/{} {}: {}{}", d, trials.size(), t.relative.string(), row.status,
                       fresh ? " (up to date)" : "");
        }
      };
      rows = runStudy(trials, out, ro, run, progress);
    } else {
      rows = summarizeStudy(trials, out, o->method);
    }
    std::size_t n_failed = 0;
    for (const auto& r : rows) n_failed += r.status != "ok";
    if (!o->trial.empty()) {
      // A task of a scheduler: the summary is the summarising job's.
      if (const int sig = g_stop_signal.load()) return 128 + sig;
      return n_failed ? 1 : 0;
    }
    std::error_code ec;
    fs::create_directories(out, ec);
    writeFileAtomically((out / "summary.csv").string(), summaryCsv(rows));
    writeFileAtomically((out / "summary.md").string(), summaryMarkdown(rows));
    spdlog::info("batch: {} trials, {} failed; summary in {}", trials.size(), n_failed,
                 (out / "summary.csv").string());
    if (const int sig = g_stop_signal.load()) {
      spdlog::error("batch interrupted (signal {}): the summary lists what ran", sig);
      return 128 + sig;
    }
    return n_failed ? 1 : 0;
  };
}

}  // namespace jointkin::cli
