// jointkin evaluate ANGLES.csv --ref REF.csv: metrics against a reference.
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cstdlib>
#include <fstream>
#include <filesystem>
#include <optional>

#include "common.hpp"
#include "jointkin/error.hpp"
#include "jointkin/evaluation/evaluate.hpp"
#include "jointkin/io/output_file.hpp"
#include "jointkin/io/text_file.hpp"
#include "jointkin/io/trial_csv.hpp"
#include "jointkin/io/chain_csv.hpp"
#include "jointkin/io/reference_csv.hpp"

namespace jointkin::cli {

void addEvaluationOptions(CLI::App* cmd, EvaluationOptions& o) {
  cmd->add_flag("!--no-align", o.align,
                "Score the raw reference (no constant misalignment correction)");
  cmd->add_option("--max-shift", o.max_shift,
                  "Search the time shift estimate[t+s] vs reference[t] over |s| <= this [samples]")
      ->capture_default_str()
      ->check(CLI::Range(0, 1000));
  cmd->add_flag("--sub-sample-shift", o.sub_sample_shift,
                "Refine the time shift below a sample (the estimate interpolated between its "
                "samples): for a reference on a clock of its own");
  cmd->add_flag("--clock-rate", o.clock_rate,
                "Also fit the two clocks' relative rate (within 1000 ppm; implies "
                "--sub-sample-shift): for clocks that drift apart over the recording");
  cmd->add_flag("!--keep-reference-glitches", o.drop_reference_glitches,
                "Keep the reference samples that the sensors' gyros contradict (tracking "
                "glitches; by default left out of the metrics when the trial is at hand)");
}

Json evaluationReport(const Evaluation& e, const EulerSequence& euler, const std::string& ref_path,
                      const std::string& what, bool with_trial) {
  if (e.glitches && !e.glitches->samples.empty()) {
    const std::vector<double>& gt = e.glitches->t;
    std::string when;
    for (std::size_t i = 0; i < gt.size() && i < 5; ++i) when += (i ? ", " : "") + shortNumber(gt[i]);
    spdlog::warn("{}{}: {} reference samples turn a body by more than the sensor's gyro turned "
                 "(tracking glitches; t = {}{} s): {}",
                 ref_path, what, gt.size(), when, gt.size() > 5 ? ", ..." : "",
                 e.glitches_dropped ? "left out of the metrics (--keep-reference-glitches keeps them)"
                                    : "kept in the metrics");
  }
  spdlog::info(
      "evaluation against {}{}: error angle {:.3f} deg RMS ({:.3f} max), RMSE per axis "
      "{:.3f}/{:.3f}/{:.3f} deg, shift {} samples, misalignments {:.2f}/{:.2f} deg, {} samples "
      "({} skipped)",
      ref_path, what, e.error_rms_deg, e.error_max_deg, e.rmse_deg[0], e.rmse_deg[1], e.rmse_deg[2],
      e.shift, rotationAngle(e.misalignment.q_S1R1, Quat::Identity()) * kDegPerRad,
      rotationAngle(e.misalignment.q_S2R2, Quat::Identity()) * kDegPerRad, e.used, e.occluded);
  if (e.clock_rate) {
    spdlog::info("{}{}: the clocks' relative rate {:.1f} ppm, shift {:.3f} samples at the middle "
                 "(--clock-rate)",
                 ref_path, what, *e.clock_rate * 1e6, e.shift_samples);
  }
  if (e.reference_jumps > 0 && !with_trial) {
    spdlog::warn(
        "{}{}: {} reference samples jump by more than {:.0f} deg from the previous one "
        "(tracking glitches?); they are kept in the metrics (with --trial, the samples its "
        "gyros contradict are left out)",
        ref_path, what, e.reference_jumps, kReferenceJumpDeg);
  }
  Json v = evaluationJson(e, euler);
  v["reference"] = ref_path;
  return v;
}

Json runEvaluation(const AnglesTable& table, const Reference& ref, const std::string& ref_path,
                   const EvaluationOptions& opt, const std::string& plot_dir,
                   const std::string& name, const std::string& markdown, const ImuTrial* trial) {
  EvaluationOptions o = opt;
  o.euler = table.euler;
  const Evaluation e = trial ? evaluateAngles(table, ref, *trial, o) : evaluateAngles(table, ref, o);
  Json v = evaluationReport(e, o.euler, ref_path, "", trial != nullptr);
  if (!plot_dir.empty()) v["plots"] = plotEvaluation(e, o.euler, plot_dir, name);
  if (!markdown.empty()) {
    writeFileAtomically(markdown, evaluationMarkdown(e, o.euler, name + " against " + ref_path));
  }
  return v;
}

/// The plot script: share/jointkin/plot.py beside the folder of the running
/// binary (installed: PREFIX/bin/jointkin -> PREFIX/share/jointkin/plot.py;
/// the build tree mirrors it), then $JOINTKIN_PLOT_SCRIPT.
std::string plotScript() {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (const fs::path exe = selfExe(); !exe.empty()) {
    for (const fs::path& p : {exe.parent_path().parent_path() / "share/jointkin/plot.py",
                              exe.parent_path() / "share/jointkin/plot.py"}) {
      if (fs::is_regular_file(p, ec)) return p.string();
    }
  }
  if (const char* env = std::getenv("JOINTKIN_PLOT_SCRIPT")) return env;
  throw InputError("--plot", 0, 0,
                   "the plot script is missing: share/jointkin/plot.py beside the jointkin "
                   "binary's folder (reinstall), or set JOINTKIN_PLOT_SCRIPT");
}

namespace {

void makePlotFolder(const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) throw InputError(dir, 0, 0, "cannot create the plot folder: " + ec.message());
}

/// The plot script on `data`, its PNGs into `dir` (made).
void runPlotScript(const std::string& dir, const std::string& data, const std::string& name) {
  const std::string script = plotScript();
  const std::vector<std::string> argv = {"/usr/bin/python3", script, data, "--out", dir,
                                         "--name", name};
  spdlog::info("plots: {} {} into {}", argv[0], script, dir);
  if (!runProcess(argv).ok()) {
    throw EstimationError("plotting failed (" + script + "; needs python3-matplotlib)");
  }
}

}  // namespace

void plotFile(const std::string& dir, const std::string& data, const std::string& name) {
  makePlotFolder(dir);
  runPlotScript(dir, OutputTransaction::readablePath(data), name);
}

std::string plotData(const std::string& dir, const std::string& file, const std::string& text,
                     const std::string& name) {
  makePlotFolder(dir);
  const std::string data = (std::filesystem::path(dir) / file).string();
  writeFileAtomically(data, text);
  runPlotScript(dir, OutputTransaction::readablePath(data), name);
  return data;
}

void requireAnatomicalColumns(const AnglesTable& table, const std::string& path) {
  if (table.anatomical_deg.empty()) {
    throw InputError(path, 1, 0,
                     "no flexion_deg, adduction_deg, rotation_deg columns: write the angles with "
                     "smooth --anatomical (or filter --anatomical)");
  }
}

Json plotEvaluation(const Evaluation& e, const EulerSequence& euler, const std::string& dir,
                           const std::string& name) {
  Json v = Json::object();
  v["data"] = plotData(dir, name + "_evaluation.csv", evaluationCsv(e, euler), name);
  v["folder"] = dir;
  return v;
}

namespace {

/// A chain's reference: a header with NAME_q_w columns and no q1_w.
bool isChainReference(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  long n = 0;
  const std::vector<std::string> h = in ? readHeaderFields(in, n, path) : std::vector<std::string>{};
  if (std::find(h.begin(), h.end(), "q1_w") != h.end()) return false;
  return std::any_of(h.begin(), h.end(), [](const std::string& c) {
    return c.size() > 4 && c.compare(c.size() - 4, 4, "_q_w") == 0;
  });
}

/// The joint of --joint PARENT-CHILD, or the one the angles file's name
/// ends with (_PARENT-CHILD), both the reference's bodies.
std::pair<std::string, std::string> referenceJoint(const ChainReference& ref,
                                                   const std::string& given,
                                                   const std::string& stem) {
  std::vector<std::pair<std::size_t, std::size_t>> found;
  if (!given.empty()) {
    if (const auto j = ref.findJoint(given)) found.push_back(*j);
  } else {
    for (std::size_t i = stem.find('_'); i != std::string::npos; i = stem.find('_', i + 1)) {
      if (const auto j = ref.findJoint(stem.substr(i + 1))) found.push_back(*j);
    }
  }
  std::string bodies;
  for (const std::string& n : ref.names) bodies += (bodies.empty() ? "" : ", ") + n;
  if (found.empty()) {
    throw InputError("--joint", 0, 0,
                     (given.empty() ? "the angles file's name does not end with a joint of the reference's bodies"
                                    : "'" + given + "' is not PARENT-CHILD of the reference's bodies") +
                         std::string(" (") + bodies + "); give --joint PARENT-CHILD");
  }
  if (found.size() > 1) {
    throw InputError("--joint", 0, 0, "the angles file's name fits more than one joint; give --joint PARENT-CHILD");
  }
  return {ref.names[found.front().first], ref.names[found.front().second]};
}

}  // namespace

Runner addEvaluateCommand(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "evaluate",
      "Score an angles CSV against a reference CSV: constant misalignments (paper eq. 11), "
      "RMSE per axis, error angle, R^2, least-products regression, time shift");
  struct Opts {
    std::string angles, ref, report = "-", euler = "xyz", plot, markdown, trial, joint;
    EvaluationOptions e;
    bool anatomical = false;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("angles", o->angles, "Angles CSV (output of smooth or filter)")->required();
  cmd->add_option("--ref", o->ref,
                  "Reference CSV: t, q1_w..q1_z, q2_w..q2_z (q_BR1, q_BR2), or a chain's: "
                  "NAME_q_w..NAME_q_z per sensor (with --joint)")
      ->required();
  cmd->add_option("--joint", o->joint,
                  "With a chain's reference: the joint PARENT-CHILD the angles are of (default: "
                  "from the angles file's name, PREFIX_PARENT-CHILD.csv as smooth/filter write it)");
  cmd->add_option("--report,-o", o->report, "Where to write the metrics JSON ('-' = stdout)")
      ->capture_default_str();
  cmd->add_option("--euler", o->euler, "Euler sequence for the per-axis metrics")
      ->capture_default_str();
  addEvaluationOptions(cmd, o->e);
  cmd->add_option("--trial", o->trial,
                  "The trial CSV the angles came from: reference samples its gyros contradict "
                  "(tracking glitches) are found and left out");
  cmd->add_option("--plot", o->plot, "Folder for PNG plots (share/jointkin/plot.py, matplotlib)");
  cmd->add_option("--markdown", o->markdown, "Also write the metrics as a Markdown report");
  cmd->add_flag("--anatomical", o->anatomical,
                "Score the anatomical columns (flexion_deg, adduction_deg, rotation_deg) against "
                "a --ref with the same columns (e.g. simulate's PREFIX_truth.csv)");
  return [o]() {
    checkOutputs({{"--report", o->report}, {"--markdown", o->markdown}}, {o->angles, o->ref, o->trial});
    if (o->anatomical) {
      if (!o->plot.empty() || !o->markdown.empty()) {
        throw InputError(o->plot.empty() ? "--markdown" : "--plot", 0, 0,
                         "not with --anatomical (the anatomical metrics are JSON only)");
      }
      if (!o->trial.empty()) {
        throw InputError("--trial", 0, 0,
                         "not with --anatomical (the glitch check is for a quaternion reference)");
      }
      const AnglesTable table = readAnglesCsv(o->angles);
      requireAnatomicalColumns(table, o->angles);
      const AnatomicalEvaluation e = evaluateAnatomical(table, readAnatomicalCsv(o->ref));
      spdlog::info("anatomical against {}: RMSE flexion {:.3f}, adduction {:.3f}, rotation {:.3f} "
                   "deg ({:.3f}/{:.3f}/{:.3f} after a constant offset), {} samples",
                   o->ref, e.rmse_deg[0], e.rmse_deg[1], e.rmse_deg[2], e.rmse_offset_removed_deg[0],
                   e.rmse_offset_removed_deg[1], e.rmse_offset_removed_deg[2], e.used);
      if (!e.side_warning.empty()) spdlog::warn("{}: {}", o->angles, e.side_warning);
      Json v = Json::object();
      v["input"] = o->angles;
      v["reference"] = o->ref;
      v["anatomical"] = anatomicalEvaluationJson(e);
      writeFileAtomically(o->report, json::dump(v, 2) + "\n");
      return 0;
    }
    AnglesTable table = readAnglesCsv(o->angles);
    table.euler = EulerSequence::parse(o->euler);
    const std::string stem = std::filesystem::path(o->angles).stem().string();
    // A chain's reference: the joint's two bodies (and with --trial, its two sensors).
    std::optional<std::pair<std::string, std::string>> joint;
    Reference ref;
    if (isChainReference(o->ref)) {
      const ChainReference chain = readChainReferenceCsv(o->ref);
      joint = referenceJoint(chain, o->joint, stem);
      ref = chain.pair(chain.find(joint->first), chain.find(joint->second));
    } else {
      if (!o->joint.empty()) {
        throw InputError("--joint", 0, 0, "--joint is for a chain's reference (NAME_q_w.. per sensor); " + o->ref + " is a two-body one");
      }
      ref = readReferenceCsv(o->ref);
    }
    std::optional<ImuTrial> trial;
    if (!o->trial.empty()) {
      if (isChainCsv(o->trial)) {
        if (!joint) {
          throw InputError(o->trial, 0, 0, "a chain trial: score its joints against a chain's reference (NAME_q_w.. per sensor)");
        }
        trial = readChainCsv(o->trial).pairNamed(joint->first, joint->second);
      } else {
        trial = readTrialCsv(o->trial);
      }
    }
    Json v = Json::object();
    v["input"] = o->angles;
    v["samples"] = table.t.size();
    if (joint) v["joint"] = joint->first + "-" + joint->second;
    v.update(runEvaluation(table, ref, o->ref, o->e, o->plot,
                           std::filesystem::path(o->angles).stem().string(), o->markdown,
                           trial ? &*trial : nullptr));
    writeFileAtomically(o->report, json::dump(v, 2) + "\n");
    return 0;
  };
}

}  // namespace jointkin::cli
