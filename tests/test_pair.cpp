// Two per-sensor recordings into one trial: generic per-sensor CSV, clock
// offset, dropouts, different rates, split at gaps, the CLI.
#include "jointkin/error.hpp"
#include "jointkin/io/angles_csv.hpp"
#include "jointkin/pairing/pair.hpp"
#include "jointkin/io/json_file.hpp"
#include "jointkin/io/output_file.hpp"
#include "test_util.hpp"

namespace jointkin {
namespace {

using test::writeSensor;

TEST(Pair, RoundTripGivesTheWideTrial) {
  test::TempDir d;
  const auto s = sim::simulate(test::simOptions("gait", 20, "good", 12));
  writeSensor(s.trial, 1, d.file("a.csv"));
  writeSensor(s.trial, 2, d.file("b.csv"));
  const PairResult p = pairImus(readImuCsv(d.file("a.csv")), readImuCsv(d.file("b.csv")));
  ASSERT_EQ(p.trials.size(), 1u);
  const ImuTrial& t = p.trials[0];
  ASSERT_EQ(t.size(), s.trial.size());
  EXPECT_LT((t.acc2 - s.trial.acc2).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LT((t.gyr1 - s.trial.gyr1).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_EQ(p.interpolated1 + p.interpolated2, 0u);
}

// Sensor 2 at twice the rate, on a clock 3 s ahead, with a 2-sample dropout:
// paired at the lower rate after the given offset, the dropout interpolated.
TEST(Pair, ClockOffsetDropoutAndDifferentRates) {
  test::TempDir d;
  const auto s = sim::simulate(test::simOptions("gait", 20, "good", 13, 200.0));
  writeSensor(s.trial, 1, d.file("a.csv"), 2);                     // 100 Hz
  writeSensor(s.trial, 2, d.file("b.csv"), 1, 3.0, {1001, 1002});  // 200 Hz
  PairOptions o;
  o.clock_offset_s = -3.0;
  const PairResult p = pairImus(readImuCsv(d.file("a.csv")), readImuCsv(d.file("b.csv")), o);
  ASSERT_EQ(p.trials.size(), 1u);
  const ImuTrial& t = p.trials[0];
  EXPECT_NEAR(t.rate_hz, 100.0, 1e-6);
  EXPECT_EQ(p.interpolated2, 2u);
  ASSERT_EQ(t.size(), s.trial.size() / 2);
  // Away from the dropout the values are the 200 Hz samples at the 100 Hz times.
  for (std::size_t k = 0; k < t.size(); k += 37) {
    if (k >= 498 && k <= 503) continue;
    EXPECT_LT((t.acc2.col(static_cast<Eigen::Index>(k)) -
               s.trial.acc2.col(static_cast<Eigen::Index>(2 * k)))
                  .norm(),
              1e-6)
        << k;
  }
}

TEST(Pair, LongDropoutNamesTheLineOrSplits) {
  test::TempDir d;
  const auto s = sim::simulate(test::simOptions("gait", 20, "good", 14));
  std::vector<std::size_t> gap;
  for (std::size_t k = 1000; k < 1010; ++k) gap.push_back(k);
  writeSensor(s.trial, 1, d.file("a.csv"));
  writeSensor(s.trial, 2, d.file("b.csv"), 1, 0.0, gap);
  try {
    pairImus(readImuCsv(d.file("a.csv")), readImuCsv(d.file("b.csv")));
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_EQ(e.file(), d.file("b.csv"));
    EXPECT_EQ(e.line(), 1002);  // header on line 1, rows 0..999 on 2..1001, then the gap
    EXPECT_NE(e.message().find("dropout of 10 samples"), std::string::npos) << e.what();
  }
  PairOptions o;
  o.split_at_gaps = true;
  const PairResult p = pairImus(readImuCsv(d.file("a.csv")), readImuCsv(d.file("b.csv")), o);
  ASSERT_EQ(p.trials.size(), 2u);
  EXPECT_EQ(p.trials[0].size(), 1000u);  // samples 0..999
  EXPECT_EQ(p.trials[1].size(), s.trial.size() - 1010);
}

// The case end to end: sensor 2 at twice the rate, on a clock
// 700.25 s ahead (no overlap: the offset must be estimated), with a
// 2-sample dropout. Paired at 100 Hz after the estimated offset.
TEST(PairCli, EstimatedOffsetDropoutAndDifferentRates) {
  test::TempDir d;
  const auto s = sim::simulate(test::simOptions("gait", 60, "good", 31, 200.0));
  writeSensor(s.trial, 1, d.file("a.csv"), 2);                        // 100 Hz
  writeSensor(s.trial, 2, d.file("b.csv"), 1, 700.25, {3001, 3002});  // 200 Hz
  const auto r =
      test::runJointkin("pair --imu1 '" + d.file("a.csv") + "' --imu2 '" + d.file("b.csv") +
                        "' -o '" + d.file("p.csv") + "' --report '" + d.file("p.json") + "'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  Json rep = json::parse(test::readText(d.file("p.json")));
  EXPECT_NEAR(rep["clock_offset_s"].get<double>(), -700.25, 0.004);
  EXPECT_TRUE(rep["clock_offset_estimate"]["applied"].get<bool>());
  EXPECT_EQ(rep["interpolated_samples2"].get<double>(), 2.0);
  EXPECT_NEAR(rep["rate_hz"].get<double>(), 100.0, 1e-6);
  EXPECT_NE(r.err.find("clock offset estimate -700.2"), std::string::npos) << r.err;
  EXPECT_GT(readTrialCsv(d.file("p.csv")).size(), 5900u);
}

// simulate --per-sensor writes the two files; with sensor 2 on its own clock
// the pairing finds the offset.
TEST(PairCli, SimulatedPerSensorFilesWithAClockOffset) {
  test::TempDir d;
  auto r = test::runJointkin(
      "-q simulate gait --duration 40 --seed 32 --per-sensor "
      "--imu2-clock 300.25 -o '" +
      d.file("s") + "'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const SingleImu a = readImuFile(d.file("s_imu1.csv")), b = readImuFile(d.file("s_imu2.csv"));
  EXPECT_NEAR(b.t.front() - a.t.front(), 300.25, 1e-9);
  r = test::runJointkin("pair --imu1 '" + d.file("s_imu1.csv") + "' --imu2 '" +
                        d.file("s_imu2.csv") + "' -o '" + d.file("p.csv") + "' --report '" +
                        d.file("p.json") + "'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  Json rep = json::parse(test::readText(d.file("p.json")));
  EXPECT_NEAR(rep["clock_offset_s"].get<double>(), -300.25, 0.003);
  // 12.5 s: the files still overlap by most of their span, but the offset is
  // beyond the search around 0; the search at aligned starts finds it.
  r = test::runJointkin(
      "-q simulate gait --duration 40 --seed 32 --per-sensor "
      "--imu2-clock 12.5 -o '" +
      d.file("s") + "'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = test::runJointkin("pair --imu1 '" + d.file("s_imu1.csv") + "' --imu2 '" +
                        d.file("s_imu2.csv") + "' -o '" + d.file("p.csv") + "' --report '" +
                        d.file("p.json") + "'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  rep = json::parse(test::readText(d.file("p.json")));
  EXPECT_NEAR(rep["clock_offset_s"].get<double>(), -12.5, 0.003);
  EXPECT_NE(r.err.find("clocks differ"), std::string::npos) << r.err;
}

/// simulate gait --vary --duration 200 --seed 2, written per sensor with
/// sensor 2's clock 0.25 s ahead and `ppm` fast.
void simulateDriftingPair(const std::string& prefix, int ppm) {
  const auto r = test::runJointkin(
      "-q simulate gait --vary --duration 200 --seed 2 --per-sensor --imu2-clock 0.25 "
      "--imu2-drift " + std::to_string(ppm) + " -o '" + prefix + "'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
}

// Sensor 2's clock 100 ppm fast (20 ms over the 200 s): the offset at the
// end differs from the start's, the pairing finds the rate and corrects it;
// kept constant (--no-clock-drift) the smoother's error grows tenfold.
TEST(PairCli, ClockThatRunsFastIsCorrected) {
  test::TempDir d;
  simulateDriftingPair(d.file("s"), 100);
  if (HasFatalFailure()) return;
  const SingleImu b = readImuFile(d.file("s_imu2.csv"));
  EXPECT_NEAR(b.t.back() - b.t.front(), (b.size() - 1) * 0.01 * (1.0 + 100e-6), 1e-9);
  const std::string files = "--imu1 '" + d.file("s_imu1.csv") + "' --imu2 '" + d.file("s_imu2.csv") + "'";
  auto r = test::runJointkin("smooth " + files + " -o '" + d.file("e.csv") + "' --report '" +
                        d.file("e.json") + "' --ref '" + d.file("s_ref.csv") + "'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("ppm against sensor 1's"), std::string::npos) << r.err;
  const Json rep = json::parse(test::readText(d.file("e.json")));
  const Json& pairing = rep["pairing"];
  ASSERT_TRUE(pairing.contains("clock_rate_ppm")) << pairing.dump();
  // t1 = t2 + offset + rate (t2 - origin) with t2 = 1.0001 t1 + 0.25:
  // rate = -1e-4 / 1.0001.
  // (each window's offset is good to about a millisecond: over 200 s, 8 ppm)
  EXPECT_NEAR(pairing["clock_rate_ppm"].get<double>(), -100.0, 8.0);
  EXPECT_GE(pairing["clock_rate_windows"].get<int>(), 3);
  const double with = rep["evaluation"]["error_angle_deg"]["rms"].get<double>();
  r = test::runJointkin("-q smooth " + files + " --no-clock-drift -o '" + d.file("n.csv") +
                        "' --report '" + d.file("n.json") + "' --ref '" + d.file("s_ref.csv") + "'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Json rep_n = json::parse(test::readText(d.file("n.json")));
  EXPECT_FALSE(rep_n["pairing"].contains("clock_rate_ppm"));
  const double without = rep_n["evaluation"]["error_angle_deg"]["rms"].get<double>();
  EXPECT_LT(with, 0.1);  // measured 0.056, on one clock 0.050, kept constant 1.25
  EXPECT_GT(without, 4.0 * with);
}

// A trial CSV whose sensors drift apart (paired with the offset kept
// constant, 400 ppm: 56 ms over the trial): the smoother does not converge,
// and the error says why instead of asking for more iterations.
TEST(PairCli, ATrialWhoseSensorsDriftApartIsExplained) {
  test::TempDir d;
  simulateDriftingPair(d.file("s"), 400);
  if (HasFatalFailure()) return;
  auto r = test::runJointkin("-q pair --imu1 '" + d.file("s_imu1.csv") + "' --imu2 '" + d.file("s_imu2.csv") +
                        "' --no-clock-drift -o '" + d.file("p.csv") + "'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = test::runJointkin("-q smooth '" + d.file("p.csv") + "' -o '" + d.file("e.csv") + "'");
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find("drift apart in time"), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("--max-iterations"), std::string::npos) << r.err;
  EXPECT_FALSE(test::fs::exists(d.file("e.csv")));
}

TEST(PairCli, SameAnglesAsTheWideCsvAndClearErrors) {
  test::TempDir d;
  const std::string wide = test::sourcePath("sample_data/sim_gait.csv");
  const ImuTrial tr = readTrialCsv(wide);
  writeSensor(tr, 1, d.file("a.csv"));
  writeSensor(tr, 2, d.file("b.csv"));
  auto r = test::runJointkin("-q pair --imu1 '" + d.file("a.csv") + "' --imu2 '" + d.file("b.csv") +
                             "' -o '" + d.file("p.csv") + "'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(readTrialCsv(d.file("p.csv")).size(), tr.size());
  const auto a = test::runJointkin("-q smooth '" + wide + "' -o '" + d.file("w.csv") + "'");
  const auto b = test::runJointkin("-q smooth --imu1 '" + d.file("a.csv") + "' --imu2 '" +
                                   d.file("b.csv") + "' -o '" + d.file("x.csv") + "'");
  ASSERT_EQ(a.exit_code, 0) << a.err;
  ASSERT_EQ(b.exit_code, 0) << b.err;
  const AnglesTable wa = readAnglesCsv(d.file("w.csv")), xa = readAnglesCsv(d.file("x.csv"));
  ASSERT_EQ(wa.t.size(), xa.t.size());
  double worst = 0;
  for (std::size_t k = 0; k < wa.t.size(); ++k)
    worst = std::max(worst, test::angleDeg(wa.q_S1S2[k], xa.q_S1S2[k]));
  EXPECT_LT(worst, 0.01);
  test::writeText(d.file("bad.csv"), "t,acc_x,acc_y,gyr_x,gyr_y,gyr_z\n0,1,2,3,4,5\n");
  r = test::runJointkin("info --imu1 '" + d.file("bad.csv") + "' --imu2 '" + d.file("b.csv") + "'");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find(d.file("bad.csv") + ":1: missing column 'acc_z'"), std::string::npos)
      << r.err;
  r = test::runJointkin("info --imu1 '" + d.file("a.csv") + "'");
  EXPECT_EQ(r.exit_code, 2);
}

}  // namespace
}  // namespace jointkin
