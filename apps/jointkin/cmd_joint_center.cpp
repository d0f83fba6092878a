// jointkin joint-center TRIAL.csv: r1, r2 from the data (Seel et al.).
#include <spdlog/spdlog.h>

#include <cmath>
#include <cstdlib>

#include "common.hpp"
#include "jointkin/estimation/joint_center.hpp"
#include "jointkin/io/output_file.hpp"

namespace jointkin::cli {

namespace {

/// An option taking auto | off | a positive cut-off [Hz]; auto = -1, off = 0.
void addCutoffOption(CLI::App* cmd, const std::string& names, double& target,
                     const std::string& help) {
  cmd->add_option_function<std::string>(
         names,
         [&target, names](const std::string& v) {
           if (v == "auto") {
             target = -1.0;
             return;
           }
           if (v == "off" || v == "0") {
             target = 0.0;
             return;
           }
           char* end = nullptr;
           const double x = std::strtod(v.c_str(), &end);
           if (end == v.c_str() || *end != '\0' || !std::isfinite(x) || !(x > 0.0)) {
             throw CLI::ValidationError(names, "must be auto, off or a positive number [Hz]");
           }
           target = x;
         },
         help)
      ->type_name("auto|off|HZ");
}

}  // namespace

void addDerivativeOptions(CLI::App* cmd, DerivativeOptions& d) {
  addCutoffOption(cmd, "--lowpass", d.lowpass_hz,
                  "Low-pass of the rates before the angular acceleration of the estimators' link, "
                  "per sensor: auto (the cut-off follows the gyro spectrum and noise, "
                  "docs/algorithms.md), off, or a cut-off [Hz] (default auto)");
}

void addJointCenterOptions(CLI::App* cmd, JointCenterOptions& o) {
  addCutoffOption(cmd, "--jc-lowpass", o.lowpass_hz,
                  "Joint-centre fit: low-pass of specific force and rates before differencing: "
                  "auto (chosen by cross-validation of the fit, docs/algorithms.md), off, or a "
                  "cut-off [Hz] (default auto)");
  cmd->add_option("--jc-samples", o.max_samples, "Samples in the well-spread subset")
      ->capture_default_str()
      ->check(CLI::Range(200, 1000000));
  cmd->add_option("--jc-loss", o.loss, "Robust loss of the final fit: cauchy | huber | none")
      ->capture_default_str()
      ->check(CLI::IsMember({"huber", "cauchy", "none"}));
  cmd->add_option("--jc-acc-bias", o.acc_bias_sigma,
                  "Estimate accelerometer biases with a prior of this std [m/s^2]; 0 = off")
      ->capture_default_str()
      ->check(kNonNegative);
  cmd->add_option("--jc-hinge-ratio", o.hinge_ratio,
                  "Near-hinge test: weakest / next singular value below this")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--jc-loss-scale", o.loss_scale,
                  "Robust loss scale [m/s^2]; 0 = 2.385 (Cauchy) or 1.345 (Huber) x the robust "
                  "spread of a first fit")
      ->capture_default_str()
      ->check(kNonNegative);
}

JointCenterResult runJointCenter(const ImuTrial& trial, const TrialCheck& check,
                                 const JointCenterOptions& o, const DerivativeOptions& d) {
  const PreparedTrial prep = prepareTrial(trial, check.initial, d);
  JointCenterResult r = estimateJointCenter(trial, prep, o);
  for (const auto& w : r.warnings) spdlog::warn("{}: joint centre: {}", trial.source, w);
  spdlog::info(
      "joint centre: r1 = [{:.4f}, {:.4f}, {:.4f}] m, r2 = [{:.4f}, {:.4f}, {:.4f}] m "
      "(residual {:.3f} m/s^2, {} samples, {:.3f} s)",
      r.r1.x(), r.r1.y(), r.r1.z(), r.r2.x(), r.r2.y(), r.r2.z(), r.rms_residual, r.samples_used,
      r.time_s);
  return r;
}

Runner addJointCenterCommand(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "joint-center",
      "Estimate the joint-centre vectors r1, r2 (sensor -> joint centre, sensor frames, m) "
      "from the data and print them as JSON");
  struct Opts {
    TrialInput in;
    JointCenterOptions jc;
    DerivativeOptions derivative;
    std::string out = "-";
  };
  auto o = std::make_shared<Opts>();
  o->in.addOptions(cmd);
  addJointCenterOptions(cmd, o->jc);
  addDerivativeOptions(cmd, o->derivative);
  cmd->add_option("--json,-o", o->out, "Where to write the JSON ('-' = stdout)")
      ->capture_default_str();
  return [o]() {
    checkOutputs({{"-o", o->out}}, {o->in.path, o->in.imu1, o->in.imu2});
    TrialCheck check;
    const ImuTrial trial = o->in.load(&check);
    const JointCenterResult r = runJointCenter(trial, check, o->jc, o->derivative);
    Json v = Json::object();
    v["input"] = trial.source;
    v["samples"] = trial.size();
    v["rate_hz"] = trial.rate_hz;
    v.update(jointCenterJson(r));
    writeFileAtomically(o->out, json::dump(v, 2) + "\n");
    return 0;
  };
}

}  // namespace jointkin::cli
