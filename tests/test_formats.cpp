// Per-sensor vendor exports (Xsens MT Manager, Movella DOT): detection,
// units, time stamps and their wrap-around, packet-counter pairing, the
// clock-offset estimate, round trips through `jointkin pair` and bad input.
#include <cmath>

#include "jointkin/error.hpp"
#include "jointkin/pairing/clock_offset.hpp"
#include "jointkin/io/angles_csv.hpp"
#include "jointkin/io/imu_csv.hpp"
#include "jointkin/io/json_file.hpp"
#include "jointkin/io/output_file.hpp"
#include "test_util.hpp"

namespace jointkin {
namespace {

// The fixtures' closed formula (tests/data/formats/README.md).
Vec3 fixtureAcc(int k) { return {0.05 + 0.001 * k, -0.02, 9.79 - 0.002 * k}; }
Vec3 fixtureGyr(int k) { return {0.01, -0.02 + 0.0005 * k, 0.5 * std::sin(0.1 * k)}; }

void expectFixtureValues(const SingleImu& s, double tol) {
  ASSERT_EQ(s.size(), 30u);
  for (int k = 0; k < 30; ++k) {
    EXPECT_LT((s.acc.col(k) - fixtureAcc(k)).norm(), tol) << k;
    EXPECT_LT((s.gyr.col(k) - fixtureGyr(k)).norm(), tol) << k;
  }
}

TEST(Formats, GenericPerSensorCsv) {
  const SingleImu s = readImuFile(test::sourcePath("tests/data/formats/generic.csv"));
  EXPECT_EQ(s.format, ImuFormat::Generic);
  EXPECT_NEAR(s.rate_hz, 100.0, 1e-6);
  EXPECT_NEAR(s.t.front(), 12.0, 1e-12);
  EXPECT_TRUE(s.counter.empty());
  expectFixtureValues(s, 1e-6);  // columns found by name, the extra one ignored
}

TEST(Formats, XsensMtManagerExport) {
  const SingleImu s = readImuFile(test::sourcePath("tests/data/formats/xsens_mtm.txt"));
  EXPECT_EQ(s.format, ImuFormat::XsensMtManager);
  EXPECT_EQ(s.time_source, "SampleTimeFine");
  EXPECT_DOUBLE_EQ(s.header_rate_hz, 100.0);
  EXPECT_NEAR(s.rate_hz, 100.0, 1e-6);
  expectFixtureValues(s, 1e-6);  // rad/s as exported
  // SampleTimeFine (10 kHz ticks) wraps at 2^32 after row 9; the counter at 65536 after row 15.
  for (std::size_t k = 1; k < s.size(); ++k) EXPECT_NEAR(s.t[k] - s.t[k - 1], 0.01, 1e-9) << k;
  ASSERT_EQ(s.counter.size(), 30u);
  EXPECT_EQ(s.counter[15], 65535);
  EXPECT_EQ(s.counter[16], 65536);
  EXPECT_EQ(s.lines.front(), 7);  // 5 metadata lines, the header, then the rows
}

TEST(Formats, XsensMtManagerWithoutSampleTimeUsesTheCounter) {
  const SingleImu s =
      readImuFile(test::sourcePath("tests/data/formats/xsens_mtm_counter_only.txt"));
  EXPECT_EQ(s.time_source, "PacketCounter");
  EXPECT_NEAR(s.t.front(), 1.0, 1e-12);  // counter 100 at 100 Hz
  EXPECT_NEAR(s.t.back(), 1.29, 1e-12);
  expectFixtureValues(s, 1e-6);
  // The older column name "Counter" is the same counter.
  test::TempDir d;
  std::string old =
      test::readText(test::sourcePath("tests/data/formats/xsens_mtm_counter_only.txt"));
  old.replace(old.find("PacketCounter"), 13, "Counter");
  test::writeText(d.file("old.txt"), old);
  const SingleImu o = readImuFile(d.file("old.txt"));
  EXPECT_EQ(o.format, ImuFormat::XsensMtManager);
  ASSERT_EQ(o.counter.size(), 30u);
  EXPECT_EQ(o.counter.front(), 100);
}

TEST(Formats, MovellaDotExport) {
  const SingleImu s = readImuFile(test::sourcePath("tests/data/formats/movella_dot.csv"));
  EXPECT_EQ(s.format, ImuFormat::MovellaDot);
  EXPECT_DOUBLE_EQ(s.header_rate_hz, 60.0);
  EXPECT_NEAR(s.rate_hz, 60.0, 0.01);
  expectFixtureValues(s, 1e-9);  // the leading zero row skipped, deg/s -> rad/s
  ASSERT_EQ(s.warnings.size(), 1u);
  EXPECT_NE(s.warnings[0].find("skipped 1 leading rows"), std::string::npos);
  // SampleTimeFine in microseconds, wrapping at 2^32 after row 4.
  for (std::size_t k = 1; k < s.size(); ++k) EXPECT_NEAR(s.t[k] - s.t[k - 1], 1.0 / 60, 2e-6);
  // An explicit unit overrides the documented one.
  TrialReadOptions o;
  o.gyr_unit = GyrUnit::RadPerSecond;
  o.gyr_unit_given = true;
  const SingleImu r = readImuFile(test::sourcePath("tests/data/formats/movella_dot.csv"), o);
  EXPECT_NEAR(r.gyr(1, 0), fixtureGyr(0).y() * 180.0 / kPi, 1e-9);
}

TEST(Formats, BadVendorInputNamesFileLineAndColumn) {
  test::TempDir d;
  const std::string good = test::readText(test::sourcePath("tests/data/formats/movella_dot.csv"));
  auto expectError = [](const std::string& path, long line, long column, const std::string& text) {
    test::expectInputError([&] { readImuFile(path); }, path, line, column, text);
  };
  // A missing gyroscope column: the header line.
  std::string noGyr = good;
  noGyr.replace(noGyr.find(",Gyr_Z"), 6, ",Foo_Z");
  test::writeText(d.file("a.csv"), noGyr);
  expectError(d.file("a.csv"), 12, -1, "missing column 'Gyr_Z'");
  // A non-number (Acc_Y of the row with counter 3, line 16, column 7).
  std::string bad = good;
  const auto row3 = bad.find("\n3,");
  bad.replace(bad.find("-0.02000000000000", row3), 17, "abc");
  test::writeText(d.file("b.csv"), bad);
  expectError(d.file("b.csv"), 16, 7, "column 'Acc_Y': not a number: 'abc'");
  // Time stamps that go backwards (not a wrap-around): row 5 (line 18) repeats
  // an earlier SampleTimeFine; a counter that steps back by 2.
  std::string back = good;
  const auto row4 = back.find("\n4,"), row5 = back.find("\n5,");
  const std::string stf4 = back.substr(back.find(',', row4) + 1, 10);
  back.replace(back.find(',', row5) + 1, 10, stf4);
  test::writeText(d.file("d.csv"), back);
  expectError(d.file("d.csv"), 18, 2, "not strictly increasing");
  std::string mtm =
      test::readText(test::sourcePath("tests/data/formats/xsens_mtm_counter_only.txt"));
  mtm.replace(mtm.find("\n00110\t"), 7, "\n00108\t");
  test::writeText(d.file("e.txt"), mtm);
  // 2 metadata lines, the header, rows from line 4 (counter 100).
  expectError(d.file("e.txt"), 14, 1, "PacketCounter goes backwards");
  // Time from the counter, and the first counter cell empty.
  std::string nocount =
      test::readText(test::sourcePath("tests/data/formats/xsens_mtm_counter_only.txt"));
  nocount.replace(nocount.find("\n00100\t"), 7, "\n\t");
  test::writeText(d.file("f.txt"), nocount);
  expectError(d.file("f.txt"), 4, 1, "column 'PacketCounter': empty cell");
  // A truncated last row (line 43), through the CLI: exit 2, file:line.
  std::string cut = good.substr(0, good.size() - 40);
  test::writeText(d.file("c.csv"), cut);
  const auto r = test::runJointkin("info --imu1 '" + d.file("c.csv") + "' --imu2 '" +
                                   test::sourcePath("tests/data/formats/movella_dot.csv") + "'");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find(d.file("c.csv") + ":43:"), std::string::npos) << r.err;
}

// --- Round trips: a simulated trial written as two vendor exports ---------

enum class Vendor { Mtm, Dot };

/// Writes sensor s of `tr` as a vendor export: time stamps from `t0_ticks`,
/// packet counters from `counter0`, samples in `drop` left out.
void writeVendor(const ImuTrial& tr, int s, Vendor v, const std::string& path, long long t0_ticks,
                 long long counter0, const std::vector<std::size_t>& drop = {}) {
  const bool mtm = v == Vendor::Mtm;
  const char sep = mtm ? '\t' : ',';
  const double tick = mtm ? 1e-4 : 1e-6;
  const double gscale = mtm ? 1.0 : 180.0 / kPi;
  std::string out;
  if (mtm) {
    out = "// Update Rate: " + std::to_string(tr.rate_hz) + "Hz\n";
    out += "PacketCounter\tSampleTimeFine\tAcc_X\tAcc_Y\tAcc_Z\tGyr_X\tGyr_Y\tGyr_Z\n";
  } else {
    out = "sep=,\nDeviceTag:,s" + std::to_string(s) + "\nOutputRate:," +
          std::to_string(static_cast<int>(tr.rate_hz)) + "Hz\n\n";
    out += "PacketCounter,SampleTimeFine,Quat_W,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z\n";
  }
  const Eigen::Matrix3Xd& a = s == 1 ? tr.acc1 : tr.acc2;
  const Eigen::Matrix3Xd& g = s == 1 ? tr.gyr1 : tr.gyr2;
  const long long wrap = mtm ? 65536 : (1LL << 32);
  for (std::size_t k = 0; k < tr.size(); ++k) {
    if (std::find(drop.begin(), drop.end(), k) != drop.end()) continue;
    const auto c = static_cast<Eigen::Index>(k);
    out += std::to_string((counter0 + static_cast<long long>(k)) % wrap);
    out += sep;
    out += std::to_string((t0_ticks + std::llround(tr.t[k] / tick)) % (1LL << 32));
    if (!mtm) out += ",1";
    for (int i = 0; i < 3; ++i) {
      out += sep;
      appendNumber(out, a(i, c), 15);
    }
    for (int i = 0; i < 3; ++i) {
      out += sep;
      appendNumber(out, g(i, c) * gscale, 15);
    }
    out += '\n';
  }
  test::writeText(path, out);
}

double worstAngleDeg(const std::string& a, const std::string& b) {
  const AnglesTable x = readAnglesCsv(a), y = readAnglesCsv(b);
  EXPECT_EQ(x.t.size(), y.t.size());
  double worst = 0.0;
  for (std::size_t k = 0; k < std::min(x.t.size(), y.t.size()); ++k) {
    worst = std::max(worst, test::angleDeg(x.q_S1S2[k], y.q_S1S2[k]));
  }
  return worst;
}

// Each format: pair -> the wide trial's samples; filter on the two files ->
// the wide trial's angles. DOT files are on one synced clock; the MT Manager
// files of one recording share packet counters (and their SampleTimeFine
// clocks here differ by hours, so only the counter pairs them).
TEST(FormatsCli, EachFormatRoundTripsThroughPair) {
  const std::string wide = test::sourcePath("sample_data/sim_gait.csv");
  const ImuTrial tr = readTrialCsv(wide);
  test::TempDir d;
  const auto ref = test::runJointkin("-q filter '" + wide + "' -o '" + d.file("w.csv") + "'");
  ASSERT_EQ(ref.exit_code, 0) << ref.err;
  for (Vendor v : {Vendor::Mtm, Vendor::Dot}) {
    const bool mtm = v == Vendor::Mtm;
    const std::string f1 = d.file(mtm ? "a.txt" : "a.csv"), f2 = d.file(mtm ? "b.txt" : "b.csv");
    writeVendor(tr, 1, v, f1, mtm ? 4294000000LL : 4294000000LL, mtm ? 65000 : 7);
    writeVendor(tr, 2, v, f2, mtm ? 123456789LL : 4294000000LL, mtm ? 65000 : 7);
    auto r = test::runJointkin("pair --imu1 '" + f1 + "' --imu2 '" + f2 + "' -o '" +
                               d.file("p.csv") + "' --report '" + d.file("p.json") + "'");
    ASSERT_EQ(r.exit_code, 0) << r.err;
    Json rep = json::parse(test::readText(d.file("p.json")));
    EXPECT_EQ(rep["paired_by"].get<std::string>(), mtm ? "packet counter" : "time stamps");
    EXPECT_EQ(rep["clock_offset_s"].get<double>(), 0.0);
    const ImuTrial p = readTrialCsv(d.file("p.csv"));
    ASSERT_EQ(p.size(), tr.size());
    EXPECT_LT((p.gyr2 - tr.gyr2).cwiseAbs().maxCoeff(), 1e-7);  // CSV print precision
    EXPECT_LT((p.acc1 - tr.acc1).cwiseAbs().maxCoeff(), 1e-7);
    r = test::runJointkin("-q filter --imu1 '" + f1 + "' --imu2 '" + f2 + "' -o '" +
                          d.file("x.csv") + "' --report '" + d.file("x.json") + "'");
    ASSERT_EQ(r.exit_code, 0) << r.err;
    Json xr = json::parse(test::readText(d.file("x.json")));
    EXPECT_EQ(xr["pairing"]["paired_by"].get<std::string>(), rep["paired_by"].get<std::string>());
    EXPECT_EQ(xr["pairing"]["imu2"].get<std::string>(), f2);
    EXPECT_LT(worstAngleDeg(d.file("w.csv"), d.file("x.csv")), 1e-4);
  }
}

// Packet counters with a dropout on sensor 2: matched by counter, the two
// missing packets interpolated and counted.
TEST(Formats, CounterPairingFillsMissingPackets) {
  test::TempDir d;
  const auto s = sim::simulate(test::simOptions("gait", 20, "good", 21));
  writeVendor(s.trial, 1, Vendor::Mtm, d.file("a.txt"), 1000, 300);
  writeVendor(s.trial, 2, Vendor::Mtm, d.file("b.txt"), 99999999, 300, {700, 701});
  const PairResult p =
      pairRecordings(readImuFile(d.file("a.txt")), readImuFile(d.file("b.txt")), PairOptions{});
  EXPECT_EQ(p.paired_by, "packet counter");
  EXPECT_EQ(p.interpolated2, 2u);
  ASSERT_EQ(p.trials.size(), 1u);
  EXPECT_EQ(p.trials[0].size(), s.trial.size());
  EXPECT_LT((p.trials[0].acc2.col(100) - s.trial.acc2.col(100)).norm(), 1e-9);
}

// Sensor 2's clock 500.613 s off and not overlapping: the offset is
// estimated from the joint-centre constraint. Overlapping files with a 43 ms
// skew: estimated and applied (with a warning). On one clock the estimate
// agrees with 0 and the samples are not resampled.
TEST(ClockOffset, EstimatedFromTheJointCentreConstraint) {
  const auto s = sim::simulate(test::simOptions("gait", 60, "good", 22));
  test::TempDir d;
  writeVendor(s.trial, 1, Vendor::Dot, d.file("a.csv"), 1000000, 0);
  writeVendor(s.trial, 2, Vendor::Dot, d.file("b.csv"), 1000000 + 500613000, 0);
  PairOptions o;
  o.offset_mode = OffsetMode::Auto;
  const SingleImu a = readImuFile(d.file("a.csv"));
  PairResult p = pairRecordings(a, readImuFile(d.file("b.csv")), o);
  ASSERT_TRUE(p.offset_check.estimated);
  EXPECT_TRUE(p.offset_check.applied);
  EXPECT_TRUE(p.offset_check.reliable);
  EXPECT_NEAR(p.clock_offset_s, -500.613, 0.002);
  EXPECT_GT(p.trials[0].size(), 5900u);

  writeVendor(s.trial, 2, Vendor::Dot, d.file("c.csv"), 1000000 + 43000, 0);
  p = pairRecordings(a, readImuFile(d.file("c.csv")), o);
  EXPECT_TRUE(p.offset_check.applied);
  EXPECT_NEAR(p.clock_offset_s, -0.043, 0.004);
  auto warned = [&](const char* what) {
    return std::any_of(p.warnings.begin(), p.warnings.end(),
                       [&](const std::string& w) { return w.find(what) != std::string::npos; });
  };
  EXPECT_TRUE(warned("clocks differ"));
  // 60 s: too short to check the clocks' drift, and said so.
  EXPECT_TRUE(warned("clock drift not checked: the overlap"));

  writeVendor(s.trial, 2, Vendor::Dot, d.file("e.csv"), 1000000, 0);
  p = pairRecordings(a, readImuFile(d.file("e.csv")), o);
  EXPECT_TRUE(p.offset_check.estimated);
  EXPECT_FALSE(p.offset_check.applied);
  EXPECT_EQ(p.clock_offset_s, 0.0);
  EXPECT_NEAR(p.offset_check.estimate_s, 0.0, 0.004);
  ASSERT_EQ(p.warnings.size(), 1u);
  EXPECT_TRUE(warned("clock drift not checked: the overlap"));
}

/// Sensor 2 of `s` on a clock 900 s off: the estimate must be refused with
/// an EstimationError whose message contains `why`.
void expectOffsetRefused(const sim::Simulation& s, const std::string& why) {
  test::TempDir d;
  writeVendor(s.trial, 1, Vendor::Dot, d.file("a.csv"), 0, 0);
  writeVendor(s.trial, 2, Vendor::Dot, d.file("b.csv"), 900000000, 0);
  PairOptions o;
  o.offset_mode = OffsetMode::Auto;
  try {
    pairRecordings(readImuFile(d.file("a.csv")), readImuFile(d.file("b.csv")), o);
    FAIL() << "no error";
  } catch (const EstimationError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find(why), std::string::npos) << m;
    // The advice once (it was given twice where the overlap was short).
    const auto first = m.find("give the offset");
    EXPECT_NE(first, std::string::npos) << m;
    EXPECT_EQ(m.find("give the offset", first + 1), std::string::npos) << m;
  } catch (const std::exception& e) {
    FAIL() << e.what();
  }
}

// Recordings too short to search the offset over.
TEST(ClockOffset, RefusesATooShortOverlap) {
  expectOffsetRefused(sim::simulate(test::simOptions("gait", 11, "good", 5)), "overlap");
}

// A recording without motion (one second at the end) is refused rather than
// aligned at random.
TEST(ClockOffset, RefusesWithoutMotion) {
  auto opt = test::simOptions("gait", 40, "good", 23);
  opt.static_s = 39;
  expectOffsetRefused(sim::simulate(opt), "clock offset");
}

// Repetitive robot motion repeats within the search range: several offsets
// fit equally well, and the estimate is refused, not guessed.
TEST(ClockOffset, RefusesAmbiguousRepetitiveMotion) {
  expectOffsetRefused(sim::simulate(test::simOptions("robot", 60, "good", 7)), "not distinct");
}

}  // namespace
}  // namespace jointkin
