// jointkin tests: the chain filter (issue 15): one MEKF over N sensors, two
// sensors as the pair filter, causality, relocks of a subtree, accuracy on
// the simulated lower limb, and the CLI.
#include <gtest/gtest.h>

#include "jointkin/chain/chain_estimator.hpp"
#include "jointkin/estimation/chain_filter.hpp"
#include "jointkin/estimation/pipeline.hpp"
#include "jointkin/io/angles_csv.hpp"
#include "jointkin/io/chain_csv.hpp"
#include "jointkin/io/text_file.hpp"
#include "jointkin/simulate/motion.hpp"
#include "chain_test_util.hpp"

namespace jointkin {
namespace {

using test::TempDir;


ChainOptions filterOptions() {
  ChainOptions co;
  co.method = "filter";
  return co;
}

// Two sensors are the chain filter's special case: without the offline r
// refits it gives the angles and sigmas of `jointkin filter --calibrate none`.
TEST(ChainFilter, TwoSensorsAreThePairFilter) {
  const sim::Simulation s = sim::simulate(test::simOptions("gait", 40.0, "good", 2));
  PipelineOptions po;
  po.method = "filter";
  po.smoother.calibrate = false;  // the chain filter refines r by its refits instead
  po.filter.jacobian_lowpass = false;  // the chain's links keep the measured vectors
  const PipelineResult pair = estimateJointAngles(s.trial, checkTrial(s.trial), po);
  const ChainTrial chain = test::twoSensorChain(s.trial);
  ChainOptions co = filterOptions();
  co.filter_refits = 0;
  co.calibrate = "none";  // the joint-centre fit's calibration, as the pair's above
  const ChainResult res = estimateChain(chain, parseChain("thigh,shank", chain.names, "test"), co);
  ASSERT_EQ(res.joints.size(), 1u);
  const std::vector<Quat> rel = pair.relative();
  ASSERT_EQ(res.joints[0].q_rel.size(), rel.size());
  double worst = 0.0, worst_sigma = 0.0;
  for (std::size_t k = 0; k < rel.size(); ++k) {
    worst =
        std::max(worst, (positiveW(rel[k]).coeffs() - positiveW(res.joints[0].q_rel[k]).coeffs())
                            .cwiseAbs()
                            .maxCoeff());
    worst_sigma = std::max(worst_sigma,
                           (pair.sigma_rel[k] - res.joints[0].sigma_rel[k]).cwiseAbs().maxCoeff());
  }
  // The pair's stream takes its step from the time stamps' median, the
  // chain from the rate: the last digits differ.
  EXPECT_LT(worst, 1e-9);
  EXPECT_LT(worst_sigma, 1e-9);
  EXPECT_EQ(res.joints[0].calibration.r1, pair.r1);
}

// The fixed-size filter and the dynamic one are the same filter; a relock
// of a joint turns its child's whole subtree, not the parent's side.
TEST(ChainFilter, FixedAndDynamicSizesAgreeAndRelockTurnsTheSubtree) {
  FilterOptions o;
  const std::vector<FilterLink> links = {{0, 1, 0.2}, {1, 2, 0.3}, {1, 3, 0.25}};
  const std::vector<double> noise = {0.003, 0.004, 0.003, 0.005};
  std::vector<Quat> q0;
  for (int i = 0; i < 4; ++i) q0.push_back(quatExp(Vec3(0.1 * i, -0.2, 0.3 + 0.05 * i)));
  const Eigen::MatrixXd P0 = initialChainCovariance(o, 4);
  ChainOrientationFilter<4> f4(o, 0.01, links, noise, q0, P0);
  ChainOrientationFilter<Eigen::Dynamic> fd(o, 0.01, links, noise, q0, P0);
  for (int k = 0; k < 200; ++k) {
    std::vector<Vec3> phi, a;
    for (int i = 0; i < 4; ++i)
      phi.push_back(0.01 * Vec3(std::sin(0.1 * k + i), 0.3, std::cos(0.07 * k)));
    for (int j = 0; j < 6; ++j) a.push_back(Vec3(0.5 * j, 9.81, std::sin(0.05 * k * (j + 1))));
    f4.predict(phi.data());
    fd.predict(phi.data());
    f4.update(a.data());
    fd.update(a.data());
  }
  for (std::size_t i = 0; i < 4; ++i) {
    EXPECT_LT((f4.q(i).coeffs() - fd.q(i).coeffs()).norm(), 1e-12) << i;
  }
  EXPECT_LT((Eigen::MatrixXd(f4.covariance()) - fd.covariance()).cwiseAbs().maxCoeff(), 1e-12);
  const Quat before0 = fd.q(0), before1 = fd.q(1), before2 = fd.q(2), before3 = fd.q(3);
  const Mat3 C = quatExp(Vec3(0, 0, 0.5)).toRotationMatrix();
  fd.relock(0, C);  // joint 0: sensor 1 and below (2, 3)
  EXPECT_LT((fd.q(0).coeffs() - before0.coeffs()).norm(), 1e-15);
  for (const auto& [now, was] :
       {std::pair{fd.q(1), before1}, {fd.q(2), before2}, {fd.q(3), before3}}) {
    EXPECT_LT(test::angleDeg(now, Quat(C) * was), 1e-9);
  }
  // Their deviations reset (uncorrelated with the root's).
  EXPECT_EQ((fd.covariance().block<3, 3>(0, 3).norm()), 0.0);
  EXPECT_NEAR(fd.covariance()(3, 3), 0.3 * 0.3, 1e-15);
}

// With the calibration window of `filter --online` the chain filter is
// causal: cutting the trial off leaves every earlier row as it was (up to
// the angular acceleration's two samples ahead).
TEST(ChainFilter, OnlineIsCausal) {
  const sim::LimbSimulation s = sim::simulateLimb(test::simOptions("gait", 45.0, "good", 4));
  ChainOptions co = filterOptions();
  co.calib_s = 20.0;
  const ChainResult full = estimateChain(s.trial, s.spec, co);
  const std::size_t m = 3500;
  ChainTrial cut = s.trial;
  cut.t.resize(m);
  for (auto* v : {&cut.acc, &cut.gyr}) {
    for (auto& x : *v) x = Eigen::Matrix3Xd(x.leftCols(static_cast<Eigen::Index>(m)));
  }
  const ChainResult part = estimateChain(cut, s.spec, co);
  EXPECT_EQ(part.filter_calibration_samples, 2001u);
  EXPECT_EQ(full.filter_refits, 0);
  for (std::size_t j = 0; j < 3; ++j) {
    for (std::size_t k = 0; k + 3 < m; ++k) {
      ASSERT_EQ(full.joints[j].q_rel[k].coeffs(), part.joints[j].q_rel[k].coeffs())
          << j << " " << k;
    }
  }
}

// The chain filter as a stream (filter --online on a chain from standard
// input): row by row it gives the whole-trial online run's orientations and
// sigmas exactly, at most two link steps behind the input; a stream shorter
// than its calibration window is an EstimationError; a time step out of
// line an InputError naming the line.
TEST(ChainFilter, StreamIsTheOnlineRun) {
  const sim::LimbSimulation s = sim::simulateLimb(test::simOptions("gait", 45.0, "good", 4));
  ChainOptions co = filterOptions();
  co.calib_s = 20.0;
  const ChainResult full = estimateChain(s.trial, s.spec, co);
  ChainStreamFilter stream(s.trial.names, s.spec, co, "test");
  std::vector<ChainStreamRow> rows;
  std::vector<Vec3> acc(4), gyr(4);
  auto push = [&](ChainStreamFilter& f, std::size_t k) {
    for (std::size_t i = 0; i < 4; ++i) {
      acc[i] = s.trial.acc[i].col(static_cast<Eigen::Index>(k));
      gyr[i] = s.trial.gyr[i].col(static_cast<Eigen::Index>(k));
    }
    f.push(s.trial.t[k], acc, gyr, static_cast<long>(k) + 2, rows);
  };
  std::size_t most_behind = 0;
  for (std::size_t k = 0; k < s.trial.size(); ++k) {
    push(stream, k);
    if (stream.started()) most_behind = std::max(most_behind, k + 1 - rows.size());
  }
  EXPECT_EQ(most_behind, 2u);  // the two newest rows wait for the 5-point difference's neighbours
  stream.finish(rows);
  ASSERT_EQ(rows.size(), s.trial.size());
  for (std::size_t k = 0; k < rows.size(); ++k) {
    ASSERT_EQ(rows[k].t, s.trial.t[k]);
    for (std::size_t i = 0; i < 4; ++i) ASSERT_EQ(rows[k].q_GS[i].coeffs(), full.q_GS[i][k].coeffs()) << k;
    for (std::size_t j = 0; j < 3; ++j) ASSERT_EQ(rows[k].sigma_rad[j], full.joints[j].sigma_rel[k]) << k;
  }
  EXPECT_EQ(stream.result().joints[1].calibration.r1, full.joints[1].calibration.r1);
  // Too short: no rows, an EstimationError at the end.
  ChainStreamFilter short_stream(s.trial.names, s.spec, co, "test");
  rows.clear();
  for (std::size_t k = 0; k < 1000; ++k) push(short_stream, k);
  EXPECT_THROW(short_stream.finish(rows), EstimationError);
  EXPECT_TRUE(rows.empty());
  // A gap after the start-up names its line.
  ChainStreamFilter gap(s.trial.names, s.spec, co, "test");
  try {
    for (std::size_t k = 0; k < 3000; ++k) {
      if (k != 2500) push(gap, k);
    }
    ADD_FAILURE() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("test:2503:1: gap in time"), std::string::npos) << e.what();
  }
}

// Four sensors on simulated gait (good grade, r and biases estimated), 90 s,
// offline: knee and ankle within the two-sensor filter's target of 0.5 deg,
// the hip (whose pelvis barely moves) within 1 deg. (Over seeds:
// docs/validation.md.)
// Offline the chain smoother's calibration solve calibrates the chain filter
// (no refits); with --calibrate none the joint-centre fits and the r refits.
TEST(ChainFilter, LowerLimbGaitWithinTheTarget) {
  const sim::LimbSimulation s = sim::simulateLimb(test::simOptions("gait", 90.0, "good", 2));
  for (const char* calibrate : {"rb", "none"}) {
    ChainOptions co = filterOptions();
    co.calibrate = calibrate;
    const ChainResult res = estimateChain(s.trial, s.spec, co);
    ASSERT_EQ(res.joints.size(), 3u);
    const bool smoother = std::string(calibrate) == "rb";
    EXPECT_EQ(res.filter_refits > 0, !smoother) << calibrate;
    EXPECT_EQ(res.filter_smoother_iterations > 0, smoother) << calibrate;
    const auto from = static_cast<std::size_t>(10.0 * s.trial.rate_hz);
    for (std::size_t j = 0; j < 3; ++j) {
      const double e = test::rmsDeg(res.joints[j].q_rel, s, j, from);
      EXPECT_LT(e, j == 0 && !smoother ? 1.0 : 0.5) << res.joints[j].name << " " << calibrate;
      EXPECT_LT((res.joints[j].calibration.r1 - s.r_parent[j]).norm(), 0.01) << res.joints[j].name;
      EXPECT_LT((res.joints[j].calibration.r2 - s.r_child[j]).norm(), 0.01) << res.joints[j].name;
      EXPECT_TRUE(res.joints[j].relock_times.empty()) << res.joints[j].name;
    }
  }
}

// When the chain smoother's calibration solve fails (here: one iteration
// allowed and no creep accepted), the filter runs with the joint-centre
// fits, as `--calibrate none` does, and the report says why.
TEST(ChainFilter, FailedCalibrationSolveFallsBackToTheFits) {
  const sim::LimbSimulation s = sim::simulateLimb(test::simOptions("gait", 40.0, "good", 3));
  ChainOptions co = filterOptions();
  co.pipeline.smoother.max_iterations = 1;
  co.pipeline.smoother.accept_angle_change_deg = 0.0;
  const ChainResult res = estimateChain(s.trial, s.spec, co);
  EXPECT_NE(res.calibration_fallback.find("did not converge"), std::string::npos)
      << res.calibration_fallback;
  EXPECT_EQ(res.filter_smoother_iterations, 0);
  ChainOptions none = filterOptions();
  none.calibrate = "none";
  const ChainResult fits = estimateChain(s.trial, s.spec, none);
  ASSERT_EQ(res.joints.size(), fits.joints.size());
  for (std::size_t j = 0; j < res.joints.size(); ++j) {
    EXPECT_LT(test::rmsDeg(res.joints[j].q_rel, s, j, 1000), 1.0) << res.joints[j].name;
    EXPECT_EQ(res.joints[j].calibration.r1, fits.joints[j].calibration.r1) << res.joints[j].name;
  }
  ChainSpec spec = s.spec;
  const Json report = chainReport(s.trial, spec, co, res);
  EXPECT_NE(report.at("filter").at("calibration_solve_failed").get<std::string>().find("converge"),
            std::string::npos);
  ASSERT_EQ(report.at("warnings").size(), 1u);
  EXPECT_NE(report.at("warnings")[0].get<std::string>().find("joint-centre fits"), std::string::npos);
}

TEST(ChainCli, FilterWritesEveryJointWithSigmasAndRefusesPairOptions) {
  TempDir tmp;
  const std::string p = tmp.file("limb");
  ASSERT_EQ(test::runJointkin("-q simulate gait --limb --duration 40 -o '" + p + "'").exit_code, 0);
  const auto r = test::runJointkin("-q filter '" + p + ".csv' --report '" + p + "_rep.json'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  for (const char* j : {"pelvis-thigh_l", "thigh_l-shank_l", "shank_l-foot_l"}) {
    const std::string f = p + "_filter_" + std::string(j) + ".csv";
    ASSERT_TRUE(test::fs::exists(f)) << j;
    const std::string text = test::readText(f);
    EXPECT_EQ(text.substr(0, text.find('\n')),
              "t,q_w,q_x,q_y,q_z,angle_x_deg,angle_y_deg,angle_z_deg,sigma_x_deg,sigma_y_deg,"
              "sigma_z_deg");
  }
  const auto rep = json::parseFile(p + "_rep.json");
  EXPECT_EQ(rep.at("method"), "filter");
  for (const char* s : {"pelvis", "thigh_l", "shank_l", "foot_l"}) {
    const double sigma = rep.at("sensor_calibration").at(s).at("gyr_bias_sigma_rad_s").get<double>();
    EXPECT_GT(sigma, 0.0) << s;
    EXPECT_LT(sigma, 2e-4) << s;
  }
  EXPECT_TRUE(rep.at("filter").contains("r_refits"));
  const auto bad = test::runJointkin("-q filter '" + p + ".csv' --r1 0.1,0,0 --r2 0,0.1,0 -o '" +
                                     tmp.file("x") + "'");
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.err.find("two sensors"), std::string::npos) << bad.err;
  EXPECT_FALSE(test::fs::exists(tmp.file("x_pelvis-thigh_l.csv")));
  const auto causal = test::runJointkin("-q filter --online '" + p + ".csv' -o '" + tmp.file("on") +
                                        "' --report '" + tmp.file("on.json") + "'");
  ASSERT_EQ(causal.exit_code, 0) << causal.err;
  EXPECT_EQ(json::parseFile(tmp.file("on.json")).at("filter").at("calibration_window_s"), 20.0);
  // The chain streamed from standard input: one wide row per sample on
  // standard output, each joint's columns those of the file's online run.
  const std::string trial = p + ".csv";  // standard input
  const auto streamed = test::runJointkin("-q filter --online", trial);
  ASSERT_EQ(streamed.exit_code, 0) << streamed.err;
  const std::vector<std::string> out = splitFields(streamed.out, '\n');
  const std::vector<std::string> head = splitFields(out[0], ',');
  ASSERT_EQ(head.size(), 31u);
  EXPECT_EQ(head[11], "thigh_l-shank_l_q_w");
  const std::vector<std::string> knee = splitFields(test::readText(tmp.file("on_thigh_l-shank_l.csv")), '\n');
  ASSERT_EQ(out.size(), knee.size());
  for (std::size_t k = 1; k < out.size(); k += 173) {
    const std::vector<std::string> a = splitFields(out[k], ','), b = splitFields(knee[k], ',');
    ASSERT_EQ(a.size(), 31u) << k;
    EXPECT_EQ(a[0], b[0]) << k;
    for (std::size_t c = 1; c < b.size(); ++c) EXPECT_EQ(a[10 + c], b[c]) << k << " " << c;
  }
  // A part of the chain; a bad row ends the stream after the rows before it.
  const auto part = test::runJointkin("-q filter --online --chain thigh_l,shank_l", trial);
  ASSERT_EQ(part.exit_code, 0) << part.err;
  EXPECT_EQ(splitFields(part.out.substr(0, part.out.find('\n')), ',').size(), 11u);
  std::vector<std::string> lines = splitFields(test::readText(trial), '\n');
  lines[2501] = "25,1,2";
  std::string broken;
  for (const auto& l : lines) broken += l + "\n";
  test::writeText(tmp.file("broken.csv"), broken);
  const auto bad_row = test::runJointkin("-q filter --online", tmp.file("broken.csv"));
  EXPECT_EQ(bad_row.exit_code, 2);
  EXPECT_NE(bad_row.err.find("<stdin>:2502:"), std::string::npos) << bad_row.err;
  EXPECT_EQ(splitFields(bad_row.out, '\n').size(), 2502u);  // the header, the 2500 rows before it, the last line end
  for (const char* flag : {"--ref x.csv", "--report r.json", "-o x.csv"}) {
    const auto refused = test::runJointkin("-q filter --online " + std::string(flag), trial);
    EXPECT_EQ(refused.exit_code, 2) << flag;
  }
  test::writeText(tmp.file("empty.csv"), "");
  const auto empty = test::runJointkin("-q filter --online --chain pelvis,thigh_l", tmp.file("empty.csv"));
  EXPECT_EQ(empty.exit_code, 2);
  EXPECT_NE(empty.err.find("empty input"), std::string::npos) << empty.err;
  const auto two = test::runJointkin("-q filter --online --chain pelvis,thigh_l",
                                     test::sourcePath("sample_data/sim_gait.csv"));
  EXPECT_EQ(two.exit_code, 2);
  EXPECT_NE(two.err.find("two-sensor trial"), std::string::npos) << two.err;
}

/// simulate gait --limb ARGS -o PREFIX, one file per sensor; the --imu
/// NAME=FILE arguments for them.
std::string simulatePerSensor(const std::string& args, const std::string& prefix) {
  const auto r = test::runJointkin("-q simulate gait --limb " + args + " -o '" + prefix + "'");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  std::string imus;
  for (const char* n : {"pelvis", "thigh_l", "shank_l", "foot_l"}) {
    imus += std::string(" --imu ") + n + "='" + prefix + "_" + n + ".csv'";
  }
  return imus;
}

// One file per sensor (--imu NAME=FILE), each on a clock of its own: the
// offsets are found joint by joint down the chain, the trial is the chain
// CSV's to within the resampling.
TEST(ChainCli, PerSensorFilesArePairedDownTheChain) {
  TempDir tmp;
  const std::string p = tmp.file("leg");
  const std::string imus = simulatePerSensor("--duration 60 --per-sensor --imu2-clock 0.25", p);
  const auto r = test::runJointkin("-q filter" + imus + " -o '" + tmp.file("f") + "' --report '" +
                                   tmp.file("f.json") + "'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto rep = json::parseFile(tmp.file("f.json"));
  const auto& sensors = rep.at("pairing").at("sensors");
  const char* names[4] = {"pelvis", "thigh_l", "shank_l", "foot_l"};
  for (int k = 0; k < 4; ++k) {
    // Sensor k's clock is k x 0.25 s ahead: its offset to the root's -k x 0.25 s.
    EXPECT_NEAR(sensors.at(names[k]).at("clock_offset_s").get<double>(), -0.25 * k, 0.004)
        << names[k];
  }
  EXPECT_TRUE(test::fs::exists(tmp.file("f_thigh_l-shank_l.csv")));
  const AnglesTable knee = readAnglesCsv(tmp.file("f_thigh_l-shank_l.csv"));
  EXPECT_GT(knee.t.size(), 5000u);  // the common span: 60 s less the largest offset
  // Malformed and conflicting inputs are refused before any work.
  const std::vector<std::string> bads = {
      " --imu pelvis '" + p + "_pelvis.csv'",                            // no NAME=
      " --imu =x.csv --imu a=y.csv",                                     // no name
      " --imu a='" + p + "_pelvis.csv' --imu a='" + p + "_foot_l.csv'",  // a name twice
      " --imu a='" + p + "_pelvis.csv' --imu b='" + p + "_pelvis.csv'",  // a file twice
      " '" + p + ".csv' --imu a='" + p + "_pelvis.csv' --imu b='" + p +
          "_foot_l.csv'",  // and TRIAL
      // a given clock offset (a chain's are per joint), refused before any file is read
      " --imu a=missing.csv --imu b='" + p + "_foot_l.csv' --clock-offset 0.3"};
  for (const std::string& bad : bads) {
    const auto e = test::runJointkin("-q smooth" + bad + " -o '" + tmp.file("x") + "'");
    EXPECT_EQ(e.exit_code, 2) << bad << "\n" << e.err;
    EXPECT_FALSE(test::fs::exists(tmp.file("x_orientations.csv"))) << bad;
  }
}

// Each sensor's clock 80 ppm faster than its parent's: every joint finds its
// child's rate against its parent's, and the chain's knee is as good as on
// the chain CSV the simulation writes on one clock (within 0.05 deg: each
// joint's rate is good to a few ppm over 160 s).
TEST(ChainCli, PerSensorClocksThatRunApartAreCorrected) {
  TempDir tmp;
  const std::string p = tmp.file("leg");
  const std::string imus = simulatePerSensor(
      "--vary --seed 2 --duration 160 --per-sensor --imu2-clock 0.25 --imu2-drift 80", p);
  const std::string ref = " --ref '" + p + "_ref.csv'";
  auto r = test::runJointkin("-q filter" + imus + " -o '" + tmp.file("f") + "' --report '" +
                             tmp.file("f.json") + "'" + ref);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto rep = json::parseFile(tmp.file("f.json"));
  const auto& sensors = rep.at("pairing").at("sensors");
  EXPECT_FALSE(sensors.at("pelvis").contains("clock_rate_ppm"));
  for (const char* n : {"thigh_l", "shank_l", "foot_l"}) {
    ASSERT_TRUE(sensors.at(n).contains("clock_rate_ppm")) << n;
    EXPECT_NEAR(sensors.at(n).at("clock_rate_ppm").get<double>(), -80.0, 10.0) << n;
  }
  auto knee = [](const Json& report) {
    for (const Json& j : report.at("joints")) {
      if (j.at("name") == "thigh_l-shank_l") return j.at("evaluation").at("error_angle_deg").at("rms").get<double>();
    }
    return 1e9;
  };
  r = test::runJointkin("-q filter '" + p + ".csv' -o '" + tmp.file("c") + "' --report '" +
                        tmp.file("c.json") + "'" + ref);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const double one_clock = knee(json::parseFile(tmp.file("c.json")));
  // measured: 0.103 deg (rates -76.3 to -78.8 ppm), on one clock 0.090, kept
  // constant (--no-clock-drift) 1.15
  EXPECT_LT(knee(rep), one_clock + 0.05) << one_clock;
}

}  // namespace
}  // namespace jointkin
