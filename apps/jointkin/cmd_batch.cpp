// jointkin batch STUDY_DIR: every trial of a study, in parallel, with a
// summary. Each trial runs as its own `jointkin smooth|filter` process (a
// failure or crash stays with its trial, with a log beside its outputs).
#include <spdlog/spdlog.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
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

std::string quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

std::string selfExe() {
  std::error_code ec;
  const fs::path p = fs::read_symlink("/proc/self/exe", ec);
  return ec ? std::string("jointkin") : p.string();
}

std::string lastLine(const fs::path& log) {
  std::ifstream in(log);
  std::string line, last;
  while (std::getline(in, line)) {
    if (!line.empty()) last = line;
  }
  const auto p = last.find("error: ");
  return p == std::string::npos ? last : last.substr(p + 7);
}

bool newer(const fs::path& a, const fs::path& b) {
  std::error_code ea, eb;
  const auto ta = fs::last_write_time(a, ea), tb = fs::last_write_time(b, eb);
  return !ea && !eb && ta >= tb;
}

}  // namespace

Runner addBatchCommand(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "batch",
      "Run smooth or filter on every trial below a study folder (NAME.csv, with NAME_ref.csv when "
      "present), in parallel, mirroring the folders in the output, with summary.csv/summary.md");
  struct Opts {
    std::string study, out, method = "smooth", summarize, tag1, tag2;
    unsigned jobs = std::max(1u, std::thread::hardware_concurrency());
    bool force = false, list = false, plot = false;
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
  cmd->add_option("--imu1-tag", o->tag1,
                  "Paired recordings instead of trial CSVs: files whose name contains this are "
                  "sensor 1's (e.g. thigh); with --imu2-tag");
  cmd->add_option("--imu2-tag", o->tag2,
                  "Sensor 2's partner: the same name with the sensor-1 tag replaced by this (e.g. "
                  "shank)");
  cmd->add_flag("--force", o->force, "Redo trials whose outputs are newer than their inputs");
  cmd->add_flag("--plot", o->plot, "Plots for trials with a reference");
  cmd->add_flag("--list", o->list, "Only print the trials, one per line");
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
    const bool paired = !o->tag1.empty();
    const auto trials =
        paired ? findStudyPairs(study, o->tag1, o->tag2, out) : findStudyTrials(study, out);
    if (o->list) {
      for (const auto& t : trials) {
        if (paired) {  // sensor 1, sensor 2, the trial's name with its sub-folder
          std::printf("%s\t%s\t%s\n", t.csv.string().c_str(), t.imu2.string().c_str(),
                      (t.relative.parent_path() / t.name).string().c_str());
        } else {
          std::printf("%s\n", t.csv.string().c_str());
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
    std::vector<SummaryRow> rows(trials.size());
    if (o->summarize.empty()) {
      const std::string exe = selfExe();
      const unsigned jobs = std::min<unsigned>(o->jobs, static_cast<unsigned>(trials.size()));
      const bool tty = isatty(STDERR_FILENO);
      std::atomic<std::size_t> next{0}, done{0}, failed{0};
      std::mutex io;
      auto work = [&]() {
        for (std::size_t i; (i = next++) < trials.size();) {
          const StudyTrial& t = trials[i];
          const TrialOutputs to = trialOutputs(t, out, o->method);
          std::error_code ec;
          fs::create_directories(to.report.parent_path(), ec);
          const bool fresh = t.problem.empty() && !o->force && fs::exists(to.report) &&
                             fs::exists(to.angles) && newer(to.report, t.csv) &&
                             (t.imu2.empty() || newer(to.report, t.imu2)) &&
                             (t.ref.empty() || newer(to.report, t.ref));
          int status = 0;
          if (!t.problem.empty()) {
            status = 2;
            writeFileAtomically(to.log.string(), "jointkin: error: " + t.problem + "\n");
          } else if (!fresh) {
            const std::string input = t.imu2.empty() ? quote(t.csv.string())
                                                     : "--imu1 " + quote(t.csv.string()) +
                                                           " --imu2 " + quote(t.imu2.string());
            std::string c = quote(exe) + " -q " + o->method + " " + input + " -o " +
                            quote(to.angles.string()) + " --report " + quote(to.report.string());
            if (!t.ref.empty()) {
              c += " --ref " + quote(t.ref.string());
              if (o->plot) c += " --plot " + quote(to.plots.string());
            }
            if (jobs > 1 && o->method == "smooth") c += " --threads 1";
            c += " > " + quote(to.log.string()) + " 2>&1";
            const int rc = std::system(c.c_str());
            status = WIFEXITED(rc) ? WEXITSTATUS(rc) : 1;
          }
          SummaryRow row;
          if (status == 0 && fs::exists(to.report)) {
            row = summaryRow(t, o->method, json::parseFile(to.report.string()));
            fs::remove(to.log, ec);
          } else {
            row.subject = t.subject;
            row.trial = t.name;
            row.method = o->method;
            row.status = "failed: " + lastLine(to.log);
            ++failed;
          }
          rows[i] = row;
          const std::size_t d = ++done;
          std::lock_guard<std::mutex> lock(io);
          if (tty) {
            const int w = 30, fill = static_cast<int>(w * d / trials.size());
            std::fprintf(stderr, "\r[%s%s] %zu/%zu trials (%zu failed)%s",
                         std::string(static_cast<std::size_t>(fill), '#').c_str(),
                         std::string(static_cast<std::size_t>(w - fill), ' ').c_str(), d,
                         trials.size(), failed.load(), d == trials.size() ? "\n" : "");
          } else {
            spdlog::info("batch: {}/{} {}: {}{}", d, trials.size(), t.relative.string(), row.status,
                         fresh ? " (up to date)" : "");
          }
        }
      };
      std::vector<std::thread> pool;
      for (unsigned j = 1; j < jobs; ++j) pool.emplace_back(work);
      work();
      for (auto& th : pool) th.join();
    } else {
      for (std::size_t i = 0; i < trials.size(); ++i) {
        const TrialOutputs to = trialOutputs(trials[i], out, o->method);
        if (fs::exists(to.report)) {
          rows[i] = summaryRow(trials[i], o->method, json::parseFile(to.report.string()));
        } else {
          rows[i].subject = trials[i].subject;
          rows[i].trial = trials[i].name;
          rows[i].method = o->method;
          rows[i].status = "failed: no report " + to.report.string();
        }
      }
    }
    std::error_code ec;
    fs::create_directories(out, ec);
    writeFileAtomically((out / "summary.csv").string(), summaryCsv(rows));
    writeFileAtomically((out / "summary.md").string(), summaryMarkdown(rows));
    std::size_t n_failed = 0;
    for (const auto& r : rows) n_failed += r.status != "ok";
    spdlog::info("batch: {} trials, {} failed; summary in {}", rows.size(), n_failed,
                 (out / "summary.csv").string());
    return n_failed ? 1 : 0;
  };
}

}  // namespace jointkin::cli
