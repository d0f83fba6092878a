// jointkin joint-center TRIAL.csv: r1, r2 from the data (Seel et al.).
#include <spdlog/spdlog.h>

#include "common.hpp"
#include "jointkin/estimation/joint_center.hpp"
#include "jointkin/io/output_file.hpp"

namespace jointkin::cli {

void addJointCenterOptions(CLI::App* cmd, JointCenterOptions& o) {
  cmd->add_option("--jc-lowpass", o.lowpass_hz,
                  "Low-pass cut-off for gyro and accelerometer before differencing [Hz]; 0 = off")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--jc-samples", o.max_samples, "Samples in the well-spread subset")
      ->capture_default_str()
      ->check(CLI::Range(200, 1000000));
  cmd->add_option("--jc-loss", o.loss, "Robust loss of the final fit: cauchy | huber | none")
      ->capture_default_str()
      ->check(CLI::IsMember({"huber", "cauchy", "none"}));
  cmd->add_option("--jc-acc-bias", o.acc_bias_sigma,
                  "Estimate accelerometer biases with a prior of this std [m/s^2]; 0 = off")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--jc-hinge-ratio", o.hinge_ratio,
                  "Near-hinge test: weakest / next singular value below this")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--jc-loss-scale", o.loss_scale,
                  "Robust loss scale [m/s^2]; 0 = 2.385 (Cauchy) or 1.345 (Huber) x the robust "
                  "spread of a first fit")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
}

JointCenterResult runJointCenter(const ImuTrial& trial, const TrialCheck& check,
                                 const JointCenterOptions& o) {
  const PreparedTrial prep = prepareTrial(trial, check.initial);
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
    std::string out = "-";
  };
  auto o = std::make_shared<Opts>();
  o->in.addOptions(cmd);
  addJointCenterOptions(cmd, o->jc);
  cmd->add_option("--json,-o", o->out, "Where to write the JSON ('-' = stdout)")
      ->capture_default_str();
  return [o]() {
    TrialCheck check;
    const ImuTrial trial = o->in.load(&check);
    const JointCenterResult r = runJointCenter(trial, check, o->jc);
    json::Value v = json::Value::object();
    v["input"] = trial.source;
    v["samples"] = trial.size();
    v["rate_hz"] = trial.rate_hz;
    v.merge(jointCenterJson(r));
    writeFileAtomically(o->out, v.dump(2) + "\n");
    return 0;
  };
}

}  // namespace jointkin::cli
