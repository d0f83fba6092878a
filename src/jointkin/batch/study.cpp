#include "jointkin/batch/study.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <atomic>

#include "jointkin/error.hpp"
#include "jointkin/io/chain_csv.hpp"
#include "jointkin/io/output_file.hpp"
#include "jointkin/parallel.hpp"
#include "jointkin/io/text_file.hpp"
#include "jointkin/io/trial_csv.hpp"

namespace jointkin {

namespace fs = std::filesystem;

namespace {

bool endsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() &&
         s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

/// Whether a CSV is a trial: "" = yes; "-" = not one (another table); else
/// why it looks like one but is not complete (a failed row, not a silent skip):
/// an empty file, a header with t and some acc/gyr columns but not all, or
/// the columns in another case.
std::string trialProblem(const fs::path& p, std::vector<std::string>* chain) {
  std::ifstream in(p, std::ios::binary);
  long line = 0;
  std::vector<std::string> names;
  try {
    names = readHeaderFields(in, line, p.string());
  } catch (const std::exception& e) {
    return p.string() + ": " + e.what();
  }
  if (names.empty()) return p.string() + ": empty file: no header";
  if (auto sensors = chainSensorNames(names); sensors.size() >= 2 && isChainHeader(names)) {
    *chain = std::move(sensors);
    return "";
  }
  auto lower = [](std::string s) {
    for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return s;
  };
  std::vector<std::string> missing, other_case;
  bool any_sensor = false;
  for (const auto& c : trialColumns()) {
    if (std::find(names.begin(), names.end(), c) != names.end()) {
      any_sensor = any_sensor || c != "t";
      continue;
    }
    const bool found = std::any_of(names.begin(), names.end(),
                                   [&](const std::string& n) { return lower(n) == c; });
    (found ? other_case : missing).push_back(c);
    any_sensor = any_sensor || (found && c != "t");
  }
  if (missing.empty() && other_case.empty()) return "";
  const bool has_t = std::any_of(names.begin(), names.end(), [&](const std::string& n) {
    return lower(n) == "t" || lower(n) == "time";
  });
  if (!has_t || !any_sensor) return "-";
  auto list = [](const std::vector<std::string>& v) {
    std::string s;
    for (const auto& c : v) s += (s.empty() ? "" : ", ") + c;
    return s;
  };
  if (!missing.empty()) return p.string() + ": not a complete trial: no column " + list(missing);
  return p.string() + ": column names are case-sensitive (lower case): " + list(other_case);
}

/// Calls f(path, regular) for every file below `study`, outside `exclude`:
/// regular files (also through a link) and, with regular false, what is not
/// a folder either (a dangling link, a FIFO, a device), so that it can be
/// reported instead of vanishing.
template <typename F>
void forEachStudyFile(const fs::path& study, const fs::path& exclude, F f) {
  const fs::path ex = exclude.empty() ? fs::path() : fs::weakly_canonical(exclude);
  for (auto it = fs::recursive_directory_iterator(study); it != fs::recursive_directory_iterator();
       ++it) {
    std::error_code ec;
    if (!ex.empty() && it->is_directory(ec) && fs::weakly_canonical(it->path()) == ex) {
      it.disable_recursion_pending();
      continue;
    }
    if (it->is_regular_file(ec)) {
      f(it->path(), true);
    } else if (!it->is_directory(ec)) {
      f(it->path(), false);
    }
  }
}

void finishTrial(StudyTrial& t, const fs::path& study) {
  const fs::path ref = t.csv.parent_path() / (t.name + "_ref.csv");
  if (fs::exists(ref)) t.ref = ref;
  // Lexically: a trial that is a link to a file elsewhere keeps its place in
  // the study (fs::relative follows the link: its outputs went beside the
  // link's target, its subject was "..").
  const fs::path base = fs::absolute(study).lexically_normal();
  t.relative = fs::absolute(t.csv).lexically_normal().lexically_relative(base);
  t.subject = t.relative.has_parent_path() ? t.relative.begin()->string() : "";
}

constexpr const char* kNotRegular =
    "not a regular file (a dangling link, a FIFO or a device): not read";

void sortTrials(std::vector<StudyTrial>& v) {
  std::sort(v.begin(), v.end(),
            [](const StudyTrial& a, const StudyTrial& b) { return a.relative < b.relative; });
}

}  // namespace

std::vector<StudyTrial> findStudyTrials(const fs::path& study, const fs::path& exclude) {
  std::vector<StudyTrial> out;
  forEachStudyFile(study, exclude, [&](const fs::path& path, bool regular) {
    if (path.extension() != ".csv") return;
    const std::string stem = path.stem().string();
    bool skip = false;
    for (const char* s : {"_ref", "_truth", "_smooth", "_filter", "_evaluation", "_angles",
                          "_orientations"}) {
      skip = skip || endsWith(stem, s);
    }
    if (skip || stem == "summary") return;
    StudyTrial t;
    const std::string problem = regular ? trialProblem(path, &t.chain) : kNotRegular;
    if (problem == "-") return;
    t.csv = path;
    t.problem = problem;
    t.name = stem;
    finishTrial(t, study);
    out.push_back(std::move(t));
  });
  sortTrials(out);
  return out;
}

std::vector<StudyTrial> findStudyPairs(const fs::path& study, const std::string& tag1,
                                       const std::string& tag2, const fs::path& exclude) {
  std::vector<StudyTrial> out;
  forEachStudyFile(study, exclude, [&](const fs::path& path, bool regular) {
    const std::string file = path.filename().string(), ext = path.extension().string();
    if (ext != ".csv" && ext != ".txt" && ext != ".tsv") return;  // recordings, not sidecars
    const auto at = file.find(tag1);
    if (at == std::string::npos || endsWith(path.stem().string(), "_ref")) return;
    StudyTrial t;
    t.csv = path;
    std::string partner = file;
    partner.replace(at, tag1.size(), tag2);
    t.imu2 = path.parent_path() / partner;
    if (!regular) {
      t.problem = kNotRegular;
    } else if (!fs::is_regular_file(t.imu2)) {
      t.problem = "no sensor-2 file " + t.imu2.string() + " beside " + path.string();
    }
    std::string name = path.stem().string();
    if (at < name.size()) name.erase(at, std::min(tag1.size(), name.size() - at));
    const auto sep = [](char c) { return c == '_' || c == '-' || c == ' ' || c == '.'; };
    while (!name.empty() && sep(name.back())) name.pop_back();
    while (!name.empty() && sep(name.front())) name.erase(0, 1);
    for (std::size_t k = 1; k < name.size(); ++k) {  // "walk__1" -> "walk_1"
      if (sep(name[k]) && sep(name[k - 1])) name.erase(k--, 1);
    }
    t.name = name.empty() ? path.parent_path().filename().string() : name;
    finishTrial(t, study);
    out.push_back(std::move(t));
  });
  sortTrials(out);
  return out;
}

void checkStudyTrials(const std::vector<StudyTrial>& trials) {
  std::map<fs::path, const StudyTrial*> by_name;
  std::map<fs::path, const StudyTrial*> by_file;
  for (const StudyTrial& t : trials) {
    const fs::path key = t.relative.parent_path() / t.name;
    const auto [at, fresh] = by_name.emplace(key, &t);
    if (!fresh) {
      throw InputError(t.csv.string(), 0, 0,
                       "maps to the trial name " + key.string() + " as " + at->second->csv.string() +
                           " does: their outputs would overwrite each other; rename one");
    }
    for (const fs::path& f : {t.csv, t.imu2}) {
      if (f.empty()) continue;
      const auto [other, first] = by_file.emplace(fs::absolute(f).lexically_normal(), &t);
      if (!first) {
        throw InputError(f.string(), 0, 0,
                         "serves two trials (" + (other->second->relative.parent_path() / other->second->name).string() +
                             " and " + key.string() + "): check the sensor tags");
      }
    }
  }
}

TrialOutputs trialOutputs(const StudyTrial& t, const fs::path& out, const std::string& method) {
  const fs::path dir = out / t.relative.parent_path();
  TrialOutputs o;
  o.angles = dir / (t.name + "_" + method + ".csv");
  o.prefix = o.angles;
  if (!t.chain.empty()) {
    o.prefix = dir / (t.name + "_" + method);
    o.angles = dir / (t.name + "_" + method + "_orientations.csv");
  }
  o.report = dir / (t.name + "_" + method + ".json");
  o.log = dir / (t.name + "_" + method + ".log");
  o.plots = dir / (t.name + "_" + method + "_plots");
  return o;
}

std::vector<SummaryRow> summaryRows(const StudyTrial& t, const std::string& method,
                                    const Json& r) {
  SummaryRow row;
  row.subject = t.subject;
  row.trial = t.name;
  row.method = method;
  using json::numberOr;
  const Json none = Json::object();
  auto member = [&](const Json& o, const char* key) -> const Json& {
    return o.is_object() && o.contains(key) ? o.at(key) : none;
  };
  row.samples = numberOr(r, "samples");
  row.duration_s = numberOr(r, "duration_s");
  row.wall_s = numberOr(member(r, "time_s"), "total");
  // The metrics: the trial's evaluation, or a chain joint's.
  auto metricsOf = [&](const Json& owner, SummaryRow& to) {
    const Json& e = member(owner, "evaluation");
    to.rmse_x = numberOr(member(e, "rmse_deg"), "x");
    to.rmse_y = numberOr(member(e, "rmse_deg"), "y");
    to.rmse_z = numberOr(member(e, "rmse_deg"), "z");
    to.err_rms = numberOr(member(e, "error_angle_deg"), "rms");
    to.err_max = numberOr(member(e, "error_angle_deg"), "max");
  };
  metricsOf(r, row);
  // The gait cycles: the trial's, or a chain joint's (its knees').
  auto gaitOf = [&](const Json& owner, SummaryRow& to) {
    const Json& g = member(owner, "gait");
    to.gait_cycles = numberOr(g, "cycles");
    to.flexion_rom = numberOr(member(member(g, "range_of_motion_deg"), "flexion"), "mean");
    to.flexion_peak = numberOr(member(g, "flexion_max_deg"), "mean");
  };
  gaitOf(r, row);
  if (t.chain.empty()) return {row};
  // A chain: the trial's row once per joint.
  std::vector<SummaryRow> rows;
  const Json& joints = member(r, "joints");
  for (const Json& j : joints.is_array() ? joints : Json::array()) {
    const Json& name = member(j, "name");
    rows.push_back(row);
    rows.back().joint = name.is_string() ? name.get<std::string>() : "";
    gaitOf(j, rows.back());
    metricsOf(j, rows.back());
  }
  return rows;
}

SummaryRow failedRow(const StudyTrial& t, const std::string& method, const std::string& why) {
  SummaryRow row;
  row.subject = t.subject;
  row.trial = t.name;
  row.method = method;
  row.status = "failed: " + (why.empty() ? std::string("no message") : why);
  return row;
}

std::vector<SummaryRow> reportRows(const StudyTrial& t, const std::string& method,
                                   const std::filesystem::path& report, std::string* why) {
  namespace fs = std::filesystem;
  why->clear();
  std::error_code ea;
  const auto t_report = fs::last_write_time(report, ea);
  for (const fs::path& in : {t.csv, t.imu2, t.ref}) {
    std::error_code eb;
    if (in.empty()) continue;
    const auto t_in = fs::last_write_time(in, eb);
    if (!ea && !eb && t_report < t_in) {
      *why = "stale report " + report.string() + " (older than " + in.string() + ")";
      return {};
    }
  }
  try {
    const Json r = json::parseFile(report.string());
    if (!r.is_object() || !r.contains("method") || r["method"] != method ||
        !r.contains("samples")) {
      *why = "not a '" + method + "' report: " + report.string();
      return {};
    }
    std::vector<SummaryRow> rows = summaryRows(t, method, r);
    if (rows.empty()) *why = "a chain trial's report without joints: " + report.string();
    return rows;
  } catch (const std::exception& e) {
    *why = std::string("unreadable report: ") + e.what();
    return {};
  }
}

namespace {

std::string csvField(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string q = "\"";
  for (char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c);
  return q + "\"";
}

void num(std::string& out, double v) {
  if (std::isfinite(v)) appendNumber(out, v, 6);
}

}  // namespace

std::string summaryCsv(const std::vector<SummaryRow>& rows) {
  std::string out =
      "subject,trial,samples,duration_s,method,wall_s,rmse_x_deg,rmse_y_deg,rmse_z_deg,"
      "error_rms_deg,error_max_deg,status,gait_cycles,flexion_rom_deg,flexion_peak_deg,joint\n";
  for (const auto& r : rows) {
    out += csvField(r.subject) + "," + csvField(r.trial) + ",";
    num(out, r.samples);
    out += ",";
    num(out, r.duration_s);
    out += "," + r.method + ",";
    num(out, r.wall_s);
    for (double v : {r.rmse_x, r.rmse_y, r.rmse_z, r.err_rms, r.err_max}) {
      out += ",";
      num(out, v);
    }
    out += "," + csvField(r.status);
    for (double v : {r.gait_cycles, r.flexion_rom, r.flexion_peak}) {
      out += ",";
      num(out, v);
    }
    out += "," + csvField(r.joint) + "\n";
  }
  return out;
}

std::string summaryMarkdown(const std::vector<SummaryRow>& rows) {
  // Trials, not rows: a chain trial has a row per joint.
  std::map<std::pair<std::string, std::string>, bool> trial_ok;
  std::size_t joint_rows = 0;
  for (const auto& r : rows) {
    trial_ok[{r.subject, r.trial}] = r.status == "ok";
    if (!r.joint.empty()) ++joint_rows;
  }
  std::size_t ok = 0, failed = 0;
  for (const auto& [key, good] : trial_ok) (good ? ok : failed)++;
  std::string out = "# Study summary\n\n" + std::to_string(trial_ok.size()) +
                    " trials: " + std::to_string(ok) + " ok, " + std::to_string(failed) +
                    " failed.\n\n";
  if (joint_rows) {
    out += "Chain trials give a row per joint in summary.csv (" + std::to_string(joint_rows) +
           " joint rows).\n\n";
  }
  // Mean and max of each metric across the trials that have it, overall and
  // per subject; a chain's joints each in a group of their own.
  struct Acc {
    std::vector<double> v[5];
  };
  std::map<std::string, Acc> groups;
  for (const auto& r : rows) {
    if (r.status != "ok") continue;
    const double m[5] = {r.rmse_x, r.rmse_y, r.rmse_z, r.err_rms, r.err_max};
    const std::string joint = r.joint.empty() ? "" : ", joint " + r.joint;
    for (const std::string& g :
         {"(all)" + joint, (r.subject.empty() ? std::string("(top)") : r.subject) + joint}) {
      for (int i = 0; i < 5; ++i) {
        if (std::isfinite(m[i])) groups[g].v[i].push_back(m[i]);
      }
    }
  }
  out +=
      "| group | trials | RMSE x ° mean / max | RMSE y ° mean / max | RMSE z ° mean / max | "
      "error rms ° mean / max | error max ° mean / max |\n|---|---|---|---|---|---|---|\n";
  char buf[64];
  for (const auto& [g, acc] : groups) {
    out += "| " + g + " | " + std::to_string(acc.v[3].size()) + " |";
    for (const auto& v : acc.v) {
      if (v.empty()) {
        out += " – |";
        continue;
      }
      double s = 0, mx = 0;
      for (double x : v) s += x, mx = std::max(mx, x);
      std::snprintf(buf, sizeof buf, " %.2f / %.2f |", s / static_cast<double>(v.size()), mx);
      out += buf;
    }
    out += "\n";
  }
  if (groups.empty()) out += "| (no trial with a reference) | 0 | | | | | |\n";
  if (failed) {
    out += "\n## Failed\n\n";
    for (const auto& r : rows) {
      if (r.status != "ok") out += "- " + r.subject + "/" + r.trial + ": " + r.status + "\n";
    }
  }
  return out;
}

namespace {

namespace fs = std::filesystem;

/// The last non-empty line of a trial's log, without the "error: " prefix.
std::string lastLogLine(const fs::path& log) {
  std::ifstream in(log);
  std::string line, last;
  while (std::getline(in, line)) {
    if (!line.empty()) last = line;
  }
  const auto p = last.find("error: ");
  return p == std::string::npos ? last : last.substr(p + 7);
}

std::vector<SummaryRow> flatten(const std::vector<std::vector<SummaryRow>>& per_trial) {
  std::vector<SummaryRow> out;
  for (const auto& rows : per_trial) out.insert(out.end(), rows.begin(), rows.end());
  return out;
}

/// The files a chain trial's report lists in `outputs` (its per-joint
/// angles), only those named PREFIX_*.csv beside the prefix; none when it
/// cannot be read.
std::vector<fs::path> reportedOutputs(const fs::path& report, const fs::path& prefix) {
  std::vector<fs::path> files;
  if (!fs::exists(report)) return files;
  const std::string head = prefix.filename().string() + "_";
  try {
    const Json r = json::parseFile(report.string());
    if (r.is_object() && r.contains("outputs") && r["outputs"].is_array()) {
      for (const Json& f : r["outputs"]) {
        if (!f.is_string()) continue;
        const fs::path p(f.get<std::string>());
        const std::string name = p.filename().string();
        if (p.parent_path() == prefix.parent_path() && name.rfind(head, 0) == 0 &&
            p.extension() == ".csv") {
          files.push_back(p);
        }
      }
    }
  } catch (const std::exception&) {
  }
  return files;
}

bool newer(const fs::path& a, const fs::path& b) {
  std::error_code ea, eb;
  const auto ta = fs::last_write_time(a, ea), tb = fs::last_write_time(b, eb);
  return !ea && !eb && ta >= tb;
}

}  // namespace

bool trialUpToDate(const StudyTrial& t, const TrialOutputs& to, const std::string& method,
                   std::vector<SummaryRow>* rows) {
  if (!t.problem.empty() || !fs::exists(to.report) || !fs::exists(to.angles)) return false;
  for (const fs::path& in : {t.csv, t.imu2, t.ref}) {
    if (!in.empty() && !newer(to.report, in)) return false;
  }
  std::string why;
  std::vector<SummaryRow> r = reportRows(t, method, to.report, &why);  // an unreadable one is redone
  if (why.empty() && rows) *rows = std::move(r);
  return why.empty();
}

std::vector<SummaryRow> runStudy(
    const std::vector<StudyTrial>& trials, const fs::path& out, const StudyRunOptions& o,
    const std::function<TrialRun(const StudyTrial&, const TrialOutputs&)>& run,
    const std::function<void(std::size_t, std::size_t, const StudyTrial&, const SummaryRow&, bool)>&
        progress) {
  std::vector<std::vector<SummaryRow>> rows(trials.size());
  std::atomic<std::size_t> done{0}, failed{0};
  parallelFor(trials.size(), o.jobs, [&](std::size_t i) {
    const StudyTrial& t = trials[i];
    const TrialOutputs to = trialOutputs(t, out, o.method);
    std::error_code ec;
    fs::create_directories(to.report.parent_path(), ec);
    std::vector<SummaryRow> row;
    const bool fresh = !o.force && trialUpToDate(t, to, o.method, &row);
    TrialRun r;
    if (!fresh) {
      // A run that fails must not leave the outputs of an earlier one (a
      // chain's: the files its report lists).
      if (!t.chain.empty()) {
        for (const fs::path& f : reportedOutputs(to.report, to.prefix)) fs::remove(f, ec);
      }
      fs::remove(to.angles, ec);
      fs::remove(to.report, ec);
      if (!t.problem.empty()) {
        r.status = 2;
        writeFileAtomically(to.log.string(), "jointkin: error: " + t.problem + "\n");
      } else {
        r = run(t, to);
      }
    }
    std::string why;
    if (fresh) {
      fs::remove(to.log, ec);  // the row is the report's, read once above
    } else if (!r.stopped.empty()) {
      // Kept as the trial's log, so that a summary made later from the
      // output folder (`--summarize`: a Slurm task cancelled) says so too.
      why = r.stopped;
      writeFileAtomically(to.log.string(), "jointkin: error: " + why + "\n");
    } else if (r.status == 0 && fs::exists(to.report)) {
      row = reportRows(t, o.method, to.report, &why);
      if (why.empty()) fs::remove(to.log, ec);
    } else {
      why = lastLogLine(to.log);
    }
    if (!why.empty()) {
      row = {failedRow(t, o.method, why)};
      ++failed;
    }
    rows[i] = row;
    const std::size_t d = ++done;
    if (progress) progress(d, failed.load(), t, row.front(), fresh);
  });
  return flatten(rows);
}

std::vector<SummaryRow> summarizeStudy(const std::vector<StudyTrial>& trials, const fs::path& out,
                                       const std::string& method) {
  std::vector<std::vector<SummaryRow>> rows(trials.size());
  for (std::size_t i = 0; i < trials.size(); ++i) {
    const TrialOutputs to = trialOutputs(trials[i], out, method);
    // No report: the reason its run logged (as the run's own summary
    // gives it), or that it has not run.
    std::string why = fs::exists(to.log) ? lastLogLine(to.log) : std::string();
    if (why.empty()) why = "no report " + to.report.string();
    if (fs::exists(to.report)) rows[i] = reportRows(trials[i], method, to.report, &why);
    if (!why.empty()) rows[i] = {failedRow(trials[i], method, why)};
  }
  return flatten(rows);
}

std::size_t trialRows(const StudyTrial& t) {
  const auto rowsOf = [](const fs::path& f) -> std::size_t {
    std::ifstream in(f, std::ios::binary);
    std::size_t lines = 0;
    char buf[1 << 16];
    char last = '\n';  // an empty file: no line
    while (in.read(buf, sizeof buf) || in.gcount() > 0) {
      const std::streamsize got = in.gcount();
      lines += static_cast<std::size_t>(std::count(buf, buf + got, '\n'));
      last = buf[got - 1];
    }
    if (last != '\n') ++lines;  // the last line without its newline
    return lines > 0 ? lines - 1 : 0;  // the header
  };
  if (!t.problem.empty()) return 0;
  return std::max(rowsOf(t.csv), t.imu2.empty() ? 0 : rowsOf(t.imu2));
}

}  // namespace jointkin
