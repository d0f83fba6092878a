// jointkin evaluate ANGLES.csv --ref REF.csv: metrics against a reference.
#include <spdlog/spdlog.h>

#include "common.hpp"
#include "jointkin/evaluation/evaluate.hpp"
#include "jointkin/io/output_file.hpp"

namespace jointkin::cli {

void addEvaluationOptions(CLI::App* cmd, EvaluationOptions& o) {
  cmd->add_flag("!--no-align", o.align,
                "Score the raw reference (no constant misalignment correction)");
  cmd->add_option("--max-shift", o.max_shift,
                  "Search the time shift estimate[t+s] vs reference[t] over |s| <= this [samples]")
      ->capture_default_str()
      ->check(CLI::Range(0, 1000));
}

json::Value runEvaluation(const AnglesTable& table, const std::string& ref_path,
                          const EvaluationOptions& opt) {
  const Reference ref = readReferenceCsv(ref_path);
  EvaluationOptions o = opt;
  o.euler = table.euler;
  const Evaluation e = evaluateAngles(table, ref, o);
  spdlog::info(
      "evaluation against {}: error angle {:.3f} deg RMS ({:.3f} max), RMSE per axis "
      "{:.3f}/{:.3f}/{:.3f} deg, shift {} samples, misalignments {:.2f}/{:.2f} deg, {} samples "
      "({} skipped)",
      ref_path, e.error_rms_deg, e.error_max_deg, e.rmse_deg[0], e.rmse_deg[1], e.rmse_deg[2],
      e.shift, rotationAngle(e.misalignment.q_S1R1, Quat::Identity()) * kDegPerRad,
      rotationAngle(e.misalignment.q_S2R2, Quat::Identity()) * kDegPerRad, e.used, e.occluded);
  json::Value v = evaluationJson(e, o.euler);
  v["reference"] = ref_path;
  return v;
}

Runner addEvaluateCommand(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "evaluate",
      "Score an angles CSV against a reference CSV: constant misalignments (paper eq. 11), "
      "RMSE per axis, error angle, R^2, least-products regression, time shift");
  struct Opts {
    std::string angles, ref, report = "-", euler = "xyz";
    EvaluationOptions e;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("angles", o->angles, "Angles CSV (output of smooth or filter)")->required();
  cmd->add_option("--ref", o->ref, "Reference CSV: t, q1_w..q1_z, q2_w..q2_z (q_BR1, q_BR2)")
      ->required();
  cmd->add_option("--report,-o", o->report, "Where to write the metrics JSON ('-' = stdout)")
      ->capture_default_str();
  cmd->add_option("--euler", o->euler, "Euler sequence for the per-axis metrics")
      ->capture_default_str();
  addEvaluationOptions(cmd, o->e);
  return [o]() {
    AnglesTable table = readAnglesCsv(o->angles);
    table.euler = EulerSequence::parse(o->euler);
    json::Value v = json::Value::object();
    v["input"] = o->angles;
    v["samples"] = table.t.size();
    const json::Value metrics = runEvaluation(table, o->ref, o->e);
    for (const auto& kv : metrics.members()) v[kv.first] = kv.second;
    writeFileAtomically(o->report, v.dump(2) + "\n");
    return 0;
  };
}

}  // namespace jointkin::cli
