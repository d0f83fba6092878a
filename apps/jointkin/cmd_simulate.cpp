// jointkin simulate: two segments, one IMU each, with ground truth.
#include <spdlog/spdlog.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "common.hpp"
#include "jointkin/io/text_file.hpp"
#include "jointkin/error.hpp"
#include "jointkin/io/output_file.hpp"
#include "jointkin/simulate/motion.hpp"
#include "jointkin/simulate/simulator.hpp"
#include "jointkin/io/trial_writer.hpp"

namespace jointkin::cli {

namespace {

/// MemAvailable of /proc/meminfo [MB]; 0 when it cannot be read.
double availableMemoryMb() {
  std::ifstream in("/proc/meminfo");
  std::string key;
  double kb = 0.0;
  std::string unit;
  while (in >> key >> kb >> unit) {
    if (key == "MemAvailable:") return kb / 1024.0;
  }
  return 0.0;
}

}  // namespace

Runner addSimulateCommand(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "simulate",
      "Simulate two rigid segments joined by a spherical joint, one IMU on each; writes "
      "PREFIX.csv, PREFIX_ref.csv, PREFIX_truth.csv, PREFIX.json");
  struct Opts {
    sim::SimulationOptions s;
    std::string prefix;
    double gyr_noise = -1, acc_noise = -1, gyr_bias = -1, gyr_bias_rw = -1, acc_bias = -1;
    bool per_sensor = false, limb = false;
    std::string legs = "left";
    double imu2_clock = 0.0, imu2_drift_ppm = 0.0;
    std::vector<double> acc_lag_ms;
    double jitter_ms = 0.0;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("motion", o->s.motion, "gait | jog | chair | cycling | robot | arm | pendulum | arbitrary")
      ->capture_default_str()
      ->check(CLI::IsMember(sim::motionNames()));
  cmd->add_option("-o,--output", o->prefix, "Output prefix (writes PREFIX.csv, ...)")->required();
  cmd->add_option("--duration", o->s.duration_s, "Duration [s], at most a day")
      ->capture_default_str()
      ->check(CLI::Range(1.0, 86400.0));
  cmd->add_option("--rate", o->s.rate_hz, "Sampling rate [Hz]")
      ->capture_default_str()
      ->check(CLI::Range(5.0, 10000.0));
  cmd->add_option("--seed", o->s.seed, "Random seed (motion, mounting, noise)")
      ->capture_default_str();
  cmd->add_option("--static-seconds", o->s.static_s, "Still start [s]")
      ->capture_default_str()
      ->check(kNonNegative);
  cmd->add_option("--speed", o->s.speed, "Speed factor of the motion")
      ->capture_default_str()
      ->check(CLI::Range(0.05, 10.0));
  cmd->add_option("--dof", o->s.dof,
                  "Joint degrees of freedom: 1 (hinge), 2, 3; 0 = the motion's own (gait 3, "
                  "robot 2, arm 3, pendulum 1, arbitrary 3)")
      ->capture_default_str()
      ->check(CLI::Range(0, 3));
  cmd->add_option("--grade", o->s.grade_name,
                  "Sensor errors: ideal | good (gyro 0.003 rad/s, acc 0.03 m/s^2, bias 0.5 deg/s, "
                  "rw 2e-5, acc bias 0.02) | consumer (0.01, 0.08, 1.5 deg/s, 2e-4, 0.1)")
      ->capture_default_str()
      ->check(CLI::IsMember({"ideal", "good", "consumer"}));
  cmd->add_option("--gyr-noise", o->gyr_noise, "Override: gyro white noise std [rad/s]");
  cmd->add_option("--acc-noise", o->acc_noise, "Override: accelerometer white noise std [m/s^2]");
  cmd->add_option("--gyr-bias", o->gyr_bias, "Override: constant gyro bias per axis [rad/s]");
  cmd->add_option("--gyr-bias-rw", o->gyr_bias_rw,
                  "Override: gyro bias random walk [rad/s/sqrt(s)]");
  cmd->add_option("--acc-bias", o->acc_bias, "Override: accelerometer bias per axis [m/s^2]");
  cmd->add_option("--misalignment", o->s.misalignment_deg,
                  "Angle of the reference bodies' misalignment to the sensors [deg]")
      ->capture_default_str();
  cmd->add_flag("--vary", o->s.vary,
                "Draw the set-up per seed: motion parameters (gait: stride 0.7-1.1 Hz, pauses "
                "5-20 s, knee ab/adduction and rotation 2-10 deg, heel-strike impacts), |r| "
                "5-30 cm, biases up to the grade's maxima (good 0.05 m/s^2, 1 deg/s; consumer "
                "0.3 m/s^2, 3 deg/s)");
  cmd->add_flag("--limb", o->limb,
                "A lower limb of four sensors instead of two: pelvis, thigh_l, shank_l, foot_l "
                "(gait, jog, chair, cycling; the thigh and shank move as in the two-segment trial; chair "
                "rises keep the foot on the floor, the ergometer holds the hip); writes the "
                "chain CSV PREFIX.csv, PREFIX_ref.csv (per sensor NAME_q_w..z: its reference body), "
                "PREFIX_truth.csv (per joint PARENT-CHILD_q_w..z) and PREFIX.json");
  cmd->add_option("--legs", o->legs,
                  "With --limb: left (the four sensors) or both (gait, jog: thigh_r, shank_r, "
                  "foot_r too, the left leg's motion half a stride later, mirrored; a tree from "
                  "the pelvis, written as PREFIX_tree.txt for --tree)")
      ->capture_default_str()
      ->check(CLI::IsMember({"left", "both"}));
  CLI::Option* per_sensor = cmd->add_flag("--per-sensor", o->per_sensor,
                "Also write the sensors' own files PREFIX_imu1.csv, PREFIX_imu2.csv (generic "
                "per-sensor CSV, for --imu1/--imu2 and jointkin pair); with --limb "
                "PREFIX_NAME.csv per sensor (for smooth/filter --imu NAME=FILE)");
  cmd->add_option("--imu2-clock", o->imu2_clock,
                  "With --per-sensor: seconds added to sensor 2's time stamps (a clock of its "
                  "own); with --limb, the k-th sensor's clock is k times this ahead of the first's")
      ->capture_default_str()
      ->check(rangeWithoutNan(-1e6, 1e6))
      ->needs(per_sensor);
  cmd->add_option("--imu2-drift", o->imu2_drift_ppm,
                  "With --per-sensor: sensor 2's clock runs this many ppm fast (its time stamps "
                  "t (1 + ppm 1e-6) + --imu2-clock); with --limb the k-th sensor's k times this")
      ->capture_default_str()
      ->check(rangeWithoutNan(-1e4, 1e4))
      ->needs(per_sensor);
  cmd->add_option("--acc-rate", o->s.acc_native_hz,
                  "The accelerometers' native rate [Hz]: sampled there, then interpolated onto "
                  "the trial's grid (--interp), as some exports deliver them; 0: the trial's "
                  "rate, else 1 Hz to 100 kHz")
      ->capture_default_str()
      ->check(rangeWithoutNan(0.0, 1e5));
  cmd->add_option("--gyr-rate", o->s.gyr_native_hz, "The same for the gyros [Hz]")
      ->capture_default_str()
      ->check(rangeWithoutNan(0.0, 1e5));
  cmd->add_option("--interp", o->s.interp,
                  "How native samples reach the grid: linear (interpolation) or hold "
                  "(sample-and-hold)")
      ->capture_default_str()
      ->check(CLI::IsMember({"linear", "hold"}));
  cmd->add_option("--acc-lag", o->acc_lag_ms,
                  "Each accelerometer behind its own gyro [ms]: one value for both sensors or "
                  "two (sensor 1, sensor 2); within +-100")
      ->delimiter(',')
      ->expected(1, 2)
      ->check(rangeWithoutNan(-100.0, 100.0));
  cmd->add_option("--jitter", o->jitter_ms,
                  "Each native sample's instant off its time stamp by this std [ms], at most 10")
      ->capture_default_str()
      ->check(rangeWithoutNan(0.0, 10.0));
  return [o]() {
    for (const auto& [flag, f] : {std::pair{"--acc-rate", o->s.acc_native_hz},
                                  std::pair{"--gyr-rate", o->s.gyr_native_hz}}) {
      if (f != 0.0 && f < 1.0) {
        throw InputError(flag, 0, 0, "a native rate is 0 (the trial's) or 1 Hz to 100 kHz");
      }
    }
    if (!o->acc_lag_ms.empty()) {
      o->s.acc_lag1_s = 1e-3 * o->acc_lag_ms.front();
      o->s.acc_lag2_s = 1e-3 * o->acc_lag_ms.back();
    }
    o->s.jitter_s = 1e-3 * o->jitter_ms;
    if (o->legs == "both" && !o->limb) {
      throw InputError("--legs", 0, 0, "--legs both is for a limb: give --limb too");
    }
    o->s.both_legs = o->legs == "both";
    if (o->s.resampled() && o->limb) {
      throw InputError("--limb", 0, 0,
                       "--acc-rate, --gyr-rate, --acc-lag and --jitter are for two-sensor trials "
                       "(not --limb) so far");
    }
    // Sensor k's time stamps on its own clock: offset k x --imu2-clock, rate
    // k x --imu2-drift (the samples themselves are taken on the true clock).
    auto ownClock = [&o](ImuTrial tr, int k) {
      const double rate = static_cast<double>(k) * o->imu2_drift_ppm * 1e-6;
      for (double& t : tr.t) t *= 1.0 + rate;
      return tr;
    };
    // The prefix's folder is made (`-o sim/walk` in a fresh folder); the
    // files are checked before the work, as every command's outputs.
    {
      namespace fs = std::filesystem;
      const fs::path dir = fs::path(o->prefix).parent_path();
      std::error_code ec;
      if (!dir.empty() && !fs::exists(dir, ec)) {
        fs::create_directories(dir, ec);
        if (ec) throw InputError(o->prefix, 0, 0, "-o: cannot make the folder " + dir.string() + ": " + ec.message());
      }
      checkOutputs({{"-o", o->prefix + ".csv"}, {"-o", o->prefix + "_ref.csv"},
                    {"-o", o->prefix + "_truth.csv"}, {"-o", o->prefix + ".json"},
                    {"-o", o->s.both_legs ? o->prefix + "_tree.txt" : std::string()}},
                   {});
    }
    // Bounded: the whole trial and its CSV texts are held in memory, about
    // 0.9 kB per sample for two sensors (measured: 2400 s at 100 Hz, 214 MB
    // peak), 2.5 times that for a limb.
    {
      const double samples = o->s.duration_s * o->s.rate_hz;
      const double sensors = o->limb ? (o->s.both_legs ? 4.4 : 2.5) : 1.0;
      const double mb = samples * 0.9e-3 * sensors * (o->per_sensor ? 1.3 : 1.0);
      const double avail = availableMemoryMb();
      if (avail > 0.0 && mb > avail) {
        throw InputError("--duration", 0, 0,
                         shortNumber(o->s.duration_s) + " s at " + shortNumber(o->s.rate_hz) +
                             " Hz would need about " + shortNumber(std::round(mb)) + " MB; " +
                             shortNumber(std::round(avail)) +
                             " MB are available: simulate shorter pieces (different --seed)");
      }
      if (mb > 200.0) {
        spdlog::info("simulating {} s at {} Hz ({} samples, about {} MB; about {} s)", o->s.duration_s,
                     o->s.rate_hz, static_cast<long>(samples), std::lround(mb),
                     std::lround(samples * 7e-6 * sensors));
      }
    }
    sim::SimulationOptions s = o->s;
    s.grade = sim::SensorGrade::named(s.grade_name);
    if (o->gyr_noise >= 0) s.grade.gyr_noise = o->gyr_noise;
    if (o->acc_noise >= 0) s.grade.acc_noise = o->acc_noise;
    if (o->gyr_bias >= 0) s.grade.gyr_bias = o->gyr_bias;
    if (o->gyr_bias_rw >= 0) s.grade.gyr_bias_rw = o->gyr_bias_rw;
    if (o->acc_bias >= 0) s.grade.acc_bias = o->acc_bias;
    if (o->limb) {
      const sim::LimbSimulation limb = sim::simulateLimb(s);
      // Made before any is written (as the simulation's own files).
      std::vector<std::pair<std::string, std::string>> own;
      if (o->per_sensor) {
        for (std::size_t k = 0; k < limb.trial.sensors(); ++k) {
          own.emplace_back(o->prefix + "_" + limb.trial.names[k] + ".csv",
                           formatImuCsv(ownClock(limb.trial.pair(k, k), static_cast<int>(k)), 1,
                                        static_cast<double>(k) * o->imu2_clock));
        }
      }
      sim::writeLimbSimulation(limb, o->prefix);
      for (const auto& [path, text] : own) writeFileAtomically(path, text);
      if (o->per_sensor) {
        spdlog::info("wrote {}_NAME.csv per sensor (sensor k's clock k x {} s ahead, k x {} ppm fast)",
                     o->prefix, o->imu2_clock, o->imu2_drift_ppm);
      }
      spdlog::info("simulated {} s of {} on a lower limb ({} sensors, {} samples at {} Hz, grade {})",
                   s.duration_s, s.motion, limb.trial.sensors(), limb.trial.size(), s.rate_hz,
                   s.grade_name);
      spdlog::info("wrote {0}.csv, {0}_ref.csv, {0}_truth.csv, {0}.json{1}", o->prefix,
                   o->s.both_legs ? ", " + o->prefix + "_tree.txt" : std::string());
      return 0;
    }
    const sim::Simulation result = sim::simulate(s);
    sim::writeSimulation(result, o->prefix);
    spdlog::info("simulated {} s of {} ({} samples at {} Hz, grade {})", s.duration_s, s.motion,
                 result.trial.size(), s.rate_hz, s.grade_name);
    spdlog::info("wrote {0}.csv, {0}_ref.csv, {0}_truth.csv, {0}.json", o->prefix);
    if (o->per_sensor) {
      writeFileAtomically(o->prefix + "_imu1.csv", formatImuCsv(result.trial, 1));
      writeFileAtomically(o->prefix + "_imu2.csv",
                          formatImuCsv(ownClock(result.trial, 1), 2, o->imu2_clock));
      spdlog::info("wrote {0}_imu1.csv, {0}_imu2.csv (sensor 2's clock {1} s ahead, {2} ppm fast)",
                   o->prefix, o->imu2_clock, o->imu2_drift_ppm);
    }
    return 0;
  };
}

}  // namespace jointkin::cli
