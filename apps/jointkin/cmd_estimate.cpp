// jointkin smooth | filter TRIAL.csv: joint angles (Opt.-algorithm 2 or
// Filt.-algorithm 1), written as the angles CSV of CONVENTIONS.md.
#include <spdlog/spdlog.h>

#include <chrono>
#include <filesystem>

#include "common.hpp"
#include "jointkin/error.hpp"
#include "jointkin/estimation/pipeline.hpp"
#include "jointkin/io/angles_csv.hpp"
#include "jointkin/io/output_file.hpp"

namespace jointkin::cli {

namespace {

struct EstimateOpts {
  TrialInput in;
  PipelineOptions p;
  std::vector<double> r1, r2;
  std::string out, report, euler = "xyz";
};

std::optional<Vec3> vec3(const std::vector<double>& v) {
  if (v.empty()) return std::nullopt;
  return Vec3(v[0], v[1], v[2]);
}

/// Default output: NAME_METHOD.csv beside the trial.
std::string defaultOutput(const std::string& trial, const std::string& method) {
  namespace fs = std::filesystem;
  const fs::path p(trial);
  return (p.parent_path() / (p.stem().string() + "_" + method + ".csv")).string();
}

int runEstimate(const EstimateOpts& o) {
  using Clock = std::chrono::steady_clock;
  const auto t_read = Clock::now();
  TrialCheck check;
  const ImuTrial trial = o.in.load(&check);
  const double read_s = std::chrono::duration<double>(Clock::now() - t_read).count();
  const EulerSequence seq = EulerSequence::parse(o.euler);
  PipelineOptions p = o.p;
  p.r1 = vec3(o.r1);
  p.r2 = vec3(o.r2);
  if (p.r1.has_value() != p.r2.has_value()) {
    throw InputError(p.r1 ? "--r2" : "--r1", 0, 0, "give both --r1 and --r2, or neither");
  }
  PipelineResult res = estimateJointAngles(trial, check, p);
  res.times.read = read_s;

  const auto t_write = Clock::now();
  AnglesTable table;
  table.t = trial.t;
  table.q_S1S2 = res.relative();
  table.euler = seq;
  table.sigma_rad = res.sigma_rel;
  const std::string out = o.out.empty() ? defaultOutput(o.in.path, p.method) : o.out;
  writeAnglesCsv(out, table);
  res.times.write = std::chrono::duration<double>(Clock::now() - t_write).count();
  if (!o.report.empty()) {
    writeFileAtomically(o.report, pipelineReport(trial, check, p, res).dump(2) + "\n");
  }
  const double total = res.times.read + res.times.preprocess + res.times.joint_center +
                       res.times.initialise + res.times.solve + res.times.write;
  spdlog::info("{}: {} samples in {:.3f} s -> {}", p.method, trial.size(), total,
               out == "-" ? "stdout" : out);
  return 0;
}

CLI::App* addEstimateCommand(CLI::App& app, const std::string& method, const std::string& help,
                             std::shared_ptr<EstimateOpts> o) {
  auto* cmd = app.add_subcommand(method, help);
  o->p.method = method;
  o->in.addOptions(cmd);
  cmd->add_option("-o,--output", o->out,
                  "Angles CSV to write ('-' = stdout; default TRIAL_" + method + ".csv)");
  cmd->add_option("--report", o->report, "Report JSON to write (solver summary, timings, r)");
  cmd->add_option("--r1", o->r1, "Joint-centre vector of sensor 1, x,y,z [m] (default: estimated)")
      ->delimiter(',')
      ->expected(3);
  cmd->add_option("--r2", o->r2, "Joint-centre vector of sensor 2, x,y,z [m] (default: estimated)")
      ->delimiter(',')
      ->expected(3);
  cmd->add_option("--euler", o->euler, "Euler sequence of the angle columns (intrinsic)")
      ->capture_default_str();
  addJointCenterOptions(cmd, o->p.joint_center);
  cmd->add_option("--filter-link-sigma", o->p.filter.link_sigma,
                  "Filter: link noise std [m/s^2]")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--align-window", o->p.align_window_s,
                  "Seconds of motion used for the initial relative heading")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  return cmd;
}

}  // namespace

Runner addSmoothCommand(CLI::App& app) {
  auto o = std::make_shared<EstimateOpts>();
  auto* cmd = addEstimateCommand(
      app, "smooth",
      "Joint angles by optimisation-based smoothing over all samples (Opt.-algorithm 2, Ceres)",
      o);
  SmootherOptions& s = o->p.smoother;
  cmd->add_option("--link-sigma", s.link_sigma,
                  "Link noise std [m/s^2]; 0 = from the residuals at the start point")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--loss", s.loss, "Robust loss on the link: huber | cauchy | none")
      ->capture_default_str()
      ->check(CLI::IsMember({"huber", "cauchy", "none"}));
  cmd->add_option("--loss-scale", s.loss_scale, "Robust loss scale, in link sigmas")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--bias-segment", s.bias_segment_s,
                  "Gyro-bias correction: segment length [s]; 0 = keep the still-start bias")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--bias-rw", s.bias_random_walk,
                  "Gyro-bias random walk between segments [rad/s/sqrt(s)]")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--window", s.window_s,
                  "Trials longer than this (+ margins) are smoothed in windows [s]; 0 = never")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--max-iterations", s.max_iterations, "Gauss-Newton/LM iterations at most")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--threads", s.threads, "Threads for Ceres; 0 = all cores")
      ->capture_default_str();
  cmd->add_option("--sparse", s.sparse_library, "Sparse Cholesky: suitesparse | cxsparse | eigen")
      ->capture_default_str()
      ->check(CLI::IsMember({"suitesparse", "cxsparse", "eigen"}));
  cmd->add_flag("!--no-banded", s.banded_ordering,
                "Let the sparse library choose the elimination order instead of time order");
  return [o]() { return runEstimate(*o); };
}

Runner addFilterCommand(CLI::App& app) {
  auto o = std::make_shared<EstimateOpts>();
  addEstimateCommand(
      app, "filter",
      "Joint angles by the multiplicative EKF over both sensors' orientations (Filt.-algorithm 1)",
      o);
  return [o]() { return runEstimate(*o); };
}

}  // namespace jointkin::cli
