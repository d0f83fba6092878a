#include <charconv>
#include <cmath>

#include "jointkin/error.hpp"
#include "jointkin/io/text_file.hpp"
#include "jointkin/io/trial_arrays.hpp"
#include "jointkin/io/trial_csv.hpp"
#include "jointkin/model/preprocess.hpp"
#include "test_util.hpp"

namespace jointkin {
namespace {

using test::TempDir;
using test::writeText;

const char* kHeader =
    "t,acc1_x,acc1_y,acc1_z,gyr1_x,gyr1_y,gyr1_z,acc2_x,acc2_y,acc2_z,gyr2_x,gyr2_y,gyr2_z\n";

/// A valid trial at 100 Hz: sensors at rest with small rates. Row k is on
/// file line k + 2 (after the header).
std::string validRows(int n, double acc_z = 9.81, double gyr = 0.01) {
  std::string s;
  for (int k = 0; k < n; ++k) {
    char buf[256];
    std::snprintf(buf, sizeof buf, "%.2f,0.1,0.2,%g,%g,0,0,0.1,-0.2,%g,0,%g,0\n", k * 0.01, acc_z,
                  gyr, acc_z, gyr);
    s += buf;
  }
  return s;
}

/// Expects readTrialCsv to throw an InputError at `line`/`column` whose
/// message contains `text`.
void expectError(const std::string& path, long line, long column, const std::string& text,
                 const TrialReadOptions& opt = {}) {
  test::expectInputError([&] { readTrialCsv(path, opt); }, path, line, column, text);
}

TEST(TrialCsv, ReadsValidTrialAndRate) {
  TempDir d;
  writeText(d.file("a.csv"), kHeader + validRows(50));
  const ImuTrial tr = readTrialCsv(d.file("a.csv"));
  ASSERT_EQ(tr.size(), 50u);
  EXPECT_NEAR(tr.rate_hz, 100.0, 1e-6);
  EXPECT_DOUBLE_EQ(tr.acc1(2, 3), 9.81);
  EXPECT_DOUBLE_EQ(tr.acc2(1, 0), -0.2);
  EXPECT_DOUBLE_EQ(tr.gyr2(1, 7), 0.01);
}

TEST(TrialCsv, ColumnsByNameInAnyOrderWithCommentsAndExtras) {
  TempDir d;
  // Reversed columns plus an extra one, comments and a blank line.
  std::string s =
      "# recorded on a bench\n"
      "gyr2_z,gyr2_y,gyr2_x,acc2_z,acc2_y,acc2_x,extra,gyr1_z,gyr1_y,gyr1_x,acc1_z,"
      "acc1_y,acc1_x,t\n";
  for (int k = 0; k < 30; ++k) {
    s += "0.3,0.2,0.1,9.7,0.5,0.4,hello,0.03,0.02,0.01,9.8,0.05,0.04," + std::to_string(k * 0.02) +
         "\n";
    if (k == 10) s += "# a comment in the middle\n\n";
  }
  writeText(d.file("b.csv"), s);
  const ImuTrial tr = readTrialCsv(d.file("b.csv"));
  ASSERT_EQ(tr.size(), 30u);
  EXPECT_NEAR(tr.rate_hz, 50.0, 1e-9);
  EXPECT_DOUBLE_EQ(tr.acc1(0, 0), 0.04);
  EXPECT_DOUBLE_EQ(tr.gyr1(2, 0), 0.03);
  EXPECT_DOUBLE_EQ(tr.acc2(2, 29), 9.7);
  EXPECT_DOUBLE_EQ(tr.gyr2(0, 5), 0.1);
}

TEST(TrialCsv, ByteOrderMarkAndCrLf) {
  TempDir d;
  std::string s = "\xEF\xBB\xBF" + std::string(kHeader);
  for (char c : validRows(25)) {
    if (c == '\n') s += '\r';
    s += c;
  }
  writeText(d.file("bom.csv"), s);
  EXPECT_EQ(readTrialCsv(d.file("bom.csv")).size(), 25u);
}

TEST(TrialCsv, UnitConversionOnRead) {
  TempDir d;
  writeText(d.file("u.csv"), kHeader + validRows(30, 1.0, 90.0));
  TrialReadOptions opt;
  opt.acc_unit = AccUnit::G;
  opt.gyr_unit = GyrUnit::DegPerSecond;
  const ImuTrial tr = readTrialCsv(d.file("u.csv"), opt);
  EXPECT_NEAR(tr.acc1(2, 0), kStandardGravity, 1e-12);
  EXPECT_NEAR(tr.gyr1(0, 0), kPi / 2, 1e-12);
  EXPECT_EQ(parseAccUnit("g"), AccUnit::G);
  EXPECT_EQ(parseGyrUnit("deg/s"), GyrUnit::DegPerSecond);
  EXPECT_THROW(parseAccUnit("mg"), InputError);
  EXPECT_THROW(parseGyrUnit("rpm"), InputError);
  try {
    parseGyrUnit("rpm");
  } catch (const InputError& e) {
    EXPECT_TRUE(e.isBadSetting());
    EXPECT_EQ(e.setting(), Setting::GyrUnit);
    EXPECT_EQ(std::string(e.what()).rfind("gyr_unit: unknown gyroscope unit 'rpm'", 0), 0u)
        << e.what();
  }
}

// A time stamp far beyond the others: a gap of ~1e302 samples, named as
// such (its count overflowed a long before: undefined behaviour that
// fuzz_trial_arrays found under UBSan).
TEST(TrialCsvErrors, AFarOffTimeStampIsAGapNotAnOverflow) {
  double acc[15] = {}, gyr[15] = {};
  for (int k = 0; k < 5; ++k) acc[3 * k + 2] = 9.81;
  const double t[5] = {0.0, 0.01, 0.02, 0.03, 1e300};
  TrialReadOptions read;
  read.min_samples = 2;
  try {
    trialFromArrays(acc, gyr, acc, gyr, 5, 0.0, t, 0.0, "<arrays>", read);
    FAIL() << "accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("gap in time of 1e+300 s (about 1e+302 samples missing"),
              std::string::npos)
        << e.what();
  }
}

TEST(TrialCsvErrors, MissingFile) {
  expectError("/nonexistent/dir/trial.csv", 0, 0, "cannot open file");
}

TEST(TrialCsvErrors, EmptyFile) {
  TempDir d;
  writeText(d.file("e.csv"), "");
  expectError(d.file("e.csv"), 0, 0, "empty file");
}

TEST(TrialCsvErrors, OnlyCommentsIsEmpty) {
  TempDir d;
  writeText(d.file("c.csv"), "# nothing here\n#\n");
  expectError(d.file("c.csv"), 0, 0, "empty file");
}

TEST(TrialCsvErrors, NoHeader) {
  TempDir d;
  writeText(d.file("n.csv"), validRows(30));
  expectError(d.file("n.csv"), 1, 1, "no header");
}

TEST(TrialCsvErrors, MissingColumnIsNamed) {
  TempDir d;
  std::string header = kHeader;
  header.replace(header.find(",gyr2_y"), 7, ",gyrX_y");
  writeText(d.file("m.csv"), header + validRows(30));
  expectError(d.file("m.csv"), 1, 0, "missing column 'gyr2_y'");
}

TEST(TrialCsvErrors, DuplicateColumn) {
  TempDir d;
  std::string header = kHeader;
  header.insert(header.size() - 1, ",t");
  writeText(d.file("dup.csv"), header + validRows(30));
  expectError(d.file("dup.csv"), 1, 14, "appears twice");
}

TEST(TrialCsvErrors, NoDataRows) {
  TempDir d;
  writeText(d.file("h.csv"), kHeader);
  expectError(d.file("h.csv"), 2, 0, "no data rows");
}

TEST(TrialCsvErrors, NonNumericCell) {
  TempDir d;
  std::string rows = validRows(30);
  // Line 7 = row 5; column 5 = gyr1_x.
  std::string s = kHeader;
  int k = 0;
  for (std::size_t p = 0, q; (q = rows.find('\n', p)) != std::string::npos; p = q + 1, ++k) {
    std::string line = rows.substr(p, q - p);
    if (k == 5) line = "0.05,0.1,0.2,9.81,abc,0,0,0.1,-0.2,9.81,0,0.01,0";
    s += line + "\n";
  }
  writeText(d.file("x.csv"), s);
  expectError(d.file("x.csv"), 7, 5, "column 'gyr1_x': not a number: 'abc'");
}

TEST(TrialCsvErrors, EmptyCell) {
  TempDir d;
  writeText(d.file("x.csv"), kHeader + validRows(3) + "0.03,0.1,,9.81,0,0,0,0.1,-0.2,9.81,0,0,0\n");
  expectError(d.file("x.csv"), 5, 3, "empty cell");
}

TEST(TrialCsvErrors, NaNValue) {
  TempDir d;
  writeText(d.file("nan.csv"),
            kHeader + validRows(4) + "0.04,0.1,0.2,9.81,0,0,0,0.1,-0.2,nan,0,0,0\n");
  expectError(d.file("nan.csv"), 6, 10, "column 'acc2_z': non-finite value 'nan'");
}

TEST(TrialCsvErrors, InfValue) {
  TempDir d;
  writeText(d.file("inf.csv"),
            kHeader + validRows(2) + "0.02,0.1,0.2,9.81,0,0,0,0.1,-0.2,9.81,0,-inf,0\n");
  expectError(d.file("inf.csv"), 4, 12, "non-finite value '-inf'");
}

TEST(TrialCsvErrors, TruncatedRow) {
  TempDir d;
  // A file cut off in the middle of its last row.
  writeText(d.file("t.csv"), kHeader + validRows(30) + "0.30,0.1,0.2,9.8");
  expectError(d.file("t.csv"), 32, 5, "truncated row: 4 of 13 columns");
}

TEST(TrialCsvErrors, TooManyColumnsInRow) {
  TempDir d;
  writeText(d.file("w.csv"),
            kHeader + validRows(3) + "0.03,0.1,0.2,9.81,0,0,0,0.1,-0.2,9.81,0,0,0,7\n");
  expectError(d.file("w.csv"), 5, 14, "more columns than the header");
}

TEST(TrialCsvErrors, NonIncreasingTime) {
  TempDir d;
  writeText(d.file("r.csv"),
            kHeader + validRows(30) + "0.25,0.1,0.2,9.81,0,0,0,0.1,-0.2,9.81,0,0,0\n");
  expectError(d.file("r.csv"), 32, 1, "time is not strictly increasing");
}

TEST(TrialCsvErrors, GapInTimeNamesLineAndOption) {
  TempDir d;
  std::string s = kHeader + validRows(30);
  for (int k = 35; k < 60; ++k) {
    s += std::to_string(k * 0.01) + ",0.1,0.2,9.81,0,0,0,0.1,-0.2,9.81,0,0,0\n";
  }
  writeText(d.file("g.csv"), s);
  expectError(d.file("g.csv"), 32, 1, "gap in time");
  expectError(d.file("g.csv"), 32, 1, "(resample)");
}

TEST(TrialCsvErrors, IrregularSampling) {
  TempDir d;
  std::string s = kHeader + validRows(20);
  s += "0.1955,0.1,0.2,9.81,0,0,0,0.1,-0.2,9.81,0,0,0\n";  // 0.45 dt after 0.19
  for (int k = 21; k < 40; ++k) {
    s += std::to_string(k * 0.01) + ",0.1,0.2,9.81,0,0,0,0.1,-0.2,9.81,0,0,0\n";
  }
  writeText(d.file("i.csv"), s);
  expectError(d.file("i.csv"), 22, 1, "irregular sampling");
}

TEST(TrialCsv, SmallJitterIsAccepted) {
  TempDir d;
  std::string s = kHeader;
  for (int k = 0; k < 40; ++k) {
    s += std::to_string(k * 0.01 + (k % 2 ? 0.001 : -0.001)) +
         ",0.1,0.2,9.81,0,0,0,0.1,-0.2,9.81,0,0,0\n";
  }
  writeText(d.file("j.csv"), s);
  EXPECT_NEAR(readTrialCsv(d.file("j.csv")).rate_hz, 100.0, 25.0);
}

TEST(TrialCsv, ResampleFillsGap) {
  TempDir d;
  std::string s = kHeader;
  for (int k = 0; k < 60; ++k) {
    if (k >= 30 && k < 33) continue;  // three samples missing
    s += std::to_string(k * 0.01) + ",0.1,0.2,9.81," + std::to_string(k * 0.1) +
         ",0,0,0.1,-0.2,9.81,0,0,0\n";
  }
  writeText(d.file("g.csv"), s);
  TrialReadOptions opt;
  opt.resample = true;
  TrialReadInfo info;
  const ImuTrial tr = readTrialCsv(d.file("g.csv"), opt, &info);
  EXPECT_EQ(tr.size(), 60u);
  EXPECT_EQ(info.resampled_gaps, 1u);
  EXPECT_NEAR(tr.gyr1(0, 31), 3.1, 1e-9);  // linear in between
  // A gap longer than a second is not interpolated (nor a far-off stamp).
  std::string far = kHeader;
  for (int k = 0; k < 60; ++k) {
    far += std::to_string(k < 40 ? k * 0.01 : 1e6 + k * 0.01) + ",0.1,0.2,9.81,0,0,0,0.1,-0.2,9.81,0,0,0\n";
  }
  writeText(d.file("far.csv"), far);
  test::expectInputError([&] { readTrialCsv(d.file("far.csv"), opt); }, d.file("far.csv"), 42, 1,
                         "too long to interpolate");
}

TEST(TrialCsvErrors, TooFewSamples) {
  TempDir d;
  writeText(d.file("f.csv"), kHeader + validRows(5));
  expectError(d.file("f.csv"), 6, 0, "too few samples: 5");
}

TEST(TrialCsvWarnings, GyroInDegreesPerSecond) {
  TempDir d;
  writeText(d.file("deg.csv"), kHeader + validRows(100, 9.81, 40.0));
  const ImuTrial tr = readTrialCsv(d.file("deg.csv"));
  const auto w = unitWarnings(tr, std::nullopt);
  ASSERT_FALSE(w.empty());
  EXPECT_NE(w[0].find("(gyr_unit deg/s)"), std::string::npos) << w[0];
  // Beyond 50 "rad/s" it is an error at read, with the same hint.
  writeText(d.file("deg2.csv"), kHeader + validRows(100, 9.81, 60.0));
  test::expectInputError([&] { readTrialCsv(d.file("deg2.csv")); }, d.file("deg2.csv"), 2, 5,
                         "(gyr_unit deg/s)");
  try {
    readTrialCsv(d.file("deg2.csv"));
  } catch (const InputError& e) {
    EXPECT_EQ(e.setting(), Setting::GyrUnit);
    EXPECT_EQ(e.settingValue(), "deg/s");
    EXPECT_FALSE(e.isBadSetting());
  }
}

TEST(TrialCsvWarnings, AccelerometerInG) {
  TempDir d;
  writeText(d.file("g.csv"), kHeader + validRows(100, 1.0, 0.001));
  const ImuTrial tr = readTrialCsv(d.file("g.csv"));
  const auto still = initialStill(tr);
  ASSERT_TRUE(still.has_value());
  const auto w = unitWarnings(tr, still);
  ASSERT_EQ(w.size(), 2u);
  EXPECT_NE(w[0].find("(acc_unit g)"), std::string::npos) << w[0];
}

TEST(TrialCsvWarnings, PlausibleUnitsGiveNoWarning) {
  TempDir d;
  writeText(d.file("ok.csv"), kHeader + validRows(100));
  const ImuTrial tr = readTrialCsv(d.file("ok.csv"));
  EXPECT_TRUE(unitWarnings(tr, initialStill(tr)).empty());
}

}  // namespace
}  // namespace jointkin

namespace jointkin {
namespace {

// The fast decimal path must give the same double as the standard parser.
TEST(ParseDouble, MatchesFromCharsBitForBit) {
  const char* cases[] = {"0",
                         "-0.00247955",
                         "9.80665",
                         "1e-3",
                         "-12.5E+2",
                         "0.1",
                         "123456789012345",
                         "1234567890123456789",
                         "3.14159265358979323846",
                         "1e22",
                         "1e23",
                         "4.9e-324",
                         "+2.5",
                         "0.000000000000000000000001234"};
  for (const char* c : cases) {
    double a = 0, b = 0;
    const std::string s(c);
    ASSERT_TRUE(parseDouble(s.data(), s.data() + s.size(), a)) << c;
    const char* start = c[0] == '+' ? c + 1 : c;
    std::from_chars(start, c + s.size(), b);
    EXPECT_EQ(a, b) << c;
  }
  for (const char* bad : {"", "-", ".", "1.2.3", "1e", "abc", "1,5", "0x10", "1e+", "+-1", "+", "-+1"}) {
    double v;
    const std::string s(bad);
    EXPECT_FALSE(parseDouble(s.data(), s.data() + s.size(), v)) << bad;
  }
}

}  // namespace
}  // namespace jointkin
