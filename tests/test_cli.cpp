// The jointkin executable: exit codes, messages on stderr, data on stdout,
// all-or-nothing outputs (docs/conventions.md).
#include <cstdlib>

#include "jointkin/io/json_file.hpp"
#include "test_util.hpp"

namespace jointkin {
namespace {

using test::runJointkin;
using test::TempDir;

const char* kHeader =
    "t,acc1_x,acc1_y,acc1_z,gyr1_x,gyr1_y,gyr1_z,acc2_x,acc2_y,acc2_z,gyr2_x,gyr2_y,gyr2_z\n";

std::string quoted(const std::string& s) { return "'" + s + "'"; }

TEST(Cli, VersionAndHelp) {
  auto r = runJointkin("--version");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.out.find("jointkin " JOINTKIN_VERSION), std::string::npos);
  r = runJointkin("--help");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.out.find("info"), std::string::npos);
  EXPECT_NE(r.out.find("simulate"), std::string::npos);
  r = runJointkin("info --help");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.out.find("--acc-unit"), std::string::npos);
}

TEST(Cli, BadUsageIsExitCode2) {
  EXPECT_EQ(runJointkin("").exit_code, 2);
  EXPECT_EQ(runJointkin("no-such-command").exit_code, 2);
  EXPECT_EQ(runJointkin("info").exit_code, 2);  // missing TRIAL
  EXPECT_EQ(runJointkin("simulate walk -o /tmp/x").exit_code, 2);
}

TEST(Cli, InfoPrintsJsonSummaryOnStdout) {
  const auto r = runJointkin("-q info " + quoted(test::sourcePath("sample_data/sim_gait.csv")));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(r.err.empty()) << r.err;
  const auto j = json::parse(r.out);
  EXPECT_EQ(j.at("samples").get<double>(), 3000);
  EXPECT_NEAR(j.at("rate_hz").get<double>(), 100.0, 1e-6);
  EXPECT_TRUE(j.at("initial_still").is_object());
  EXPECT_NEAR(j.at("initial_still").at("end_s").get<double>(), 5.0, 0.4);
  EXPECT_EQ(j.at("warnings").size(), 0u);
}

TEST(Cli, BadInputIsExitCode2WithFileLineColumn) {
  TempDir d;
  std::string s = kHeader;
  for (int k = 0; k < 30; ++k) {
    s += std::to_string(k * 0.01) + ",0,0,9.81,0,0,0,0,0,9.81,0,0,0\n";
  }
  s += "0.30,0,0,9.81,0,oops,0,0,0,9.81,0,0,0\n";  // line 32, column 6
  test::writeText(d.file("bad.csv"), s);
  const auto r =
      runJointkin("info " + quoted(d.file("bad.csv")) + " -o " + quoted(d.file("o.json")));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find(d.file("bad.csv") + ":32:6: column 'gyr1_y'"), std::string::npos) << r.err;
  EXPECT_TRUE(r.out.empty());
  EXPECT_FALSE(test::fs::exists(d.file("o.json"))) << "no output on failure";
}

TEST(Cli, MissingFileIsExitCode2) {
  const auto r = runJointkin("info /nonexistent/trial.csv");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("/nonexistent/trial.csv: cannot open file"), std::string::npos) << r.err;
}

TEST(Cli, UnitWarningNamesTheOption) {
  TempDir d;
  std::string s = kHeader;
  for (int k = 0; k < 200; ++k) {
    s += std::to_string(k * 0.01) + ",0,0,1.0,0,0,0,0,0,1.0,0,0,0\n";
  }
  test::writeText(d.file("g.csv"), s);
  auto r = runJointkin("info " + quoted(d.file("g.csv")));
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.err.find("--acc-unit g"), std::string::npos) << r.err;
  r = runJointkin("info --acc-unit g " + quoted(d.file("g.csv")));
  EXPECT_EQ(r.err.find("--acc-unit g"), std::string::npos) << r.err;
}

TEST(Cli, OutputIntoMissingFolderFailsCleanly) {
  const auto r = runJointkin("info " + quoted(test::sourcePath("sample_data/sim_gait.csv")) +
                             " -o /nonexistent/dir/x.json");
  EXPECT_EQ(r.exit_code, 2);
  // Refused before the trial is read: the folder is checked with the plan of outputs.
  EXPECT_NE(r.err.find("/nonexistent/dir/x.json: -o: the folder /nonexistent/dir does not exist"),
            std::string::npos)
      << r.err;
}

TEST(Cli, SimulateWritesTheFourFiles) {
  TempDir d;
  const auto r =
      runJointkin("simulate robot --duration 8 --static-seconds 2 --rate 50 --seed 4 -o " +
                  quoted(d.file("rb")));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  for (const char* f : {"rb.csv", "rb_ref.csv", "rb_truth.csv", "rb.json"}) {
    EXPECT_TRUE(test::fs::exists(d.file(f))) << f;
  }
  const auto info = runJointkin("info " + quoted(d.file("rb.csv")));
  ASSERT_EQ(info.exit_code, 0) << info.err;
  EXPECT_EQ(json::parse(info.out).at("samples").get<double>(), 400);
  EXPECT_EQ(runJointkin("simulate gait --grade perfect -o " + quoted(d.file("x"))).exit_code, 2);
  // The per-sensor clocks: only with --per-sensor, and numbers (a NaN passes
  // a range's comparisons); refused before anything is written.
  for (const char* bad : {"--imu2-clock 0.3", "--imu2-drift 50", "--per-sensor --imu2-drift nan",
                          "--per-sensor --imu2-clock nan", "--per-sensor --imu2-clock inf",
                          "--per-sensor --imu2-drift 2e4"}) {
    const auto e = runJointkin("-q simulate gait --duration 8 " + std::string(bad) + " -o " +
                               quoted(d.file("bad")));
    EXPECT_EQ(e.exit_code, 2) << bad << "\n" << e.err;
    EXPECT_FALSE(test::fs::exists(d.file("bad.csv"))) << bad;
  }
}

// The huge-page re-exec (apps/jointkin/main.cpp) changes memory only: the
// same bytes come out with it and with JOINTKIN_HUGEPAGES=0. (The --online
// tests run through the exec too: stdin survives it.)
TEST(Cli, HugePageReexecChangesNothingButMemory) {
  test::TempDir d;
  const std::string trial = test::sourcePath("sample_data/sim_gait.csv");
  auto a = test::runJointkin("-q filter '" + trial + "' -o '" + d.file("a.csv") + "'");
  ASSERT_EQ(a.exit_code, 0) << a.err;
  ::setenv("JOINTKIN_HUGEPAGES", "0", 1);
  auto b = test::runJointkin("-q filter '" + trial + "' -o '" + d.file("b.csv") + "'");
  ::unsetenv("JOINTKIN_HUGEPAGES");
  ASSERT_EQ(b.exit_code, 0) << b.err;
  EXPECT_EQ(test::readText(d.file("a.csv")), test::readText(d.file("b.csv")));
  EXPECT_FALSE(test::readText(d.file("a.csv")).empty());
}

// The calibration options: the report says where r and the biases come
// from, with 1-sigma when the smoother estimated them; bad values are
// usage errors before any computation.
TEST(Cli, CalibrationOptionsAndReport) {
  TempDir d;
  const std::string trial = quoted(test::sourcePath("sample_data/sim_gait.csv"));
  auto r = runJointkin("-q smooth " + trial + " -o " + quoted(d.file("a.csv")) + " --report " +
                       quoted(d.file("a.json")) + " --calibrate r");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto j = json::parseFile(d.file("a.json"));
  EXPECT_EQ(j.at("calibration").at("source").get<std::string>(), "smoother");
  EXPECT_EQ(j.at("r1_sigma_m").size(), 3u);
  EXPECT_GT(j.at("r1_sigma_m").get<Vec3>().minCoeff(), 0.0);
  EXPECT_EQ(j.at("calibration").at("acc_bias1_sigma_m_s2").get<Vec3>().norm(), 0.0);  // held
  EXPECT_TRUE(j.at("preprocess").at("dgyr_lowpass1").is_object());
  EXPECT_GT(j.at("joint_center").at("lowpass_hz").get<double>(), 0.0);
  // Default (rb): r and the biases with their sigma, and the biases'
  // directions from the link (none held on gait).
  r = runJointkin("-q smooth " + trial + " -o " + quoted(d.file("b.csv")) + " --report " +
                  quoted(d.file("b.json")));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  j = json::parseFile(d.file("b.json"));
  EXPECT_EQ(j.at("calibration").at("source").get<std::string>(), "smoother");
  EXPECT_GT(j.at("calibration").at("acc_bias2_sigma_m_s2").get<Vec3>().minCoeff(), 0.0);
  EXPECT_EQ(j.at("solver").at("bias_directions").at("sigma_m_s2").size(), 6u);
  EXPECT_EQ(j.at("solver").at("bias_directions").at("held").get<int>(), 0);
  // none: the joint-centre fit's calibration, no sigma.
  r = runJointkin("-q smooth " + trial + " -o " + quoted(d.file("b2.csv")) + " --report " +
                  quoted(d.file("b2.json")) + " --calibrate none");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  j = json::parseFile(d.file("b2.json"));
  EXPECT_EQ(j.at("calibration").at("source").get<std::string>(), "joint-centre fit");
  EXPECT_FALSE(j.contains("r1_sigma_m"));
  EXPECT_FALSE(j.at("solver").contains("bias_directions"));
  // Given biases are held and reported as given.
  r = runJointkin("-q filter " + trial + " -o " + quoted(d.file("c.csv")) + " --report " +
                  quoted(d.file("c.json")) + " --acc-bias1 0.01,0,0 --acc-bias2 0,0,0.02");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  j = json::parseFile(d.file("c.json"));
  EXPECT_NEAR(j.at("calibration").at("acc_bias1").get<Vec3>().x(), 0.01, 1e-12);
  EXPECT_NEAR(j.at("calibration").at("acc_bias2").get<Vec3>().z(), 0.02, 1e-12);
  // Usage errors.
  for (const char* bad : {" --acc-bias1 0,0,0", " --lowpass fast", " --jc-lowpass -3",
                          " --calibrate all"}) {
    r = runJointkin("-q smooth " + trial + " -o " + quoted(d.file("x.csv")) + bad);
    EXPECT_EQ(r.exit_code, 2) << bad << ": " << r.err;
    EXPECT_FALSE(test::fs::exists(d.file("x.csv"))) << bad;
  }
}

// Bad option values and outputs that would overwrite an input are refused
// before anything is read or computed (issue 12, rows 4, 7, 9, 13, 14, 22).
TEST(Cli, RefusesBadOptionsBeforeComputing) {
  TempDir d;
  const std::string src = test::sourcePath("sample_data/sim_gait.csv");
  const std::string trial = d.file("t.csv");
  test::writeText(trial, test::readText(src));
  const std::string before = test::readText(trial);
  struct Case {
    std::string args, needle;
  };
  const std::vector<Case> cases = {
      {"smooth " + quoted(trial) + " -o " + quoted(trial), "refusing to overwrite"},
      {"filter " + quoted(trial) + " -o " + quoted(d.file("a.csv")) + " --report " +
           quoted(trial),
       "refusing to overwrite"},
      {"smooth " + quoted(trial) + " -o " + quoted(d.file("a.csv")) + " --report " +
           quoted(d.file("a.csv")),
       "one file"},
      {"smooth " + quoted(trial) + " -o - --report -", "mix CSV and JSON"},
      {"filter " + quoted(trial) + " -o " + quoted(d.file("a.csv")) + " --r1 nan,0,0 --r2 0,0,0",
       "--r1"},
      {"filter " + quoted(trial) + " -o " + quoted(d.file("a.csv")) + " --r1 1e9,0,0 --r2 0,0,0",
       "--r1"},
      {"smooth " + quoted(trial) + " -o " + quoted(d.file("a.csv")) + " --acc-bias1 0,0,99 "
       "--acc-bias2 0,0,0",
       "--acc-bias1"},
      {"smooth " + quoted(trial) + " -o " + quoted(d.file("a.csv")) + " --static-seconds 1000",
       "shorter than the trial"},
      {"smooth " + quoted(trial) + " -o " + quoted(d.file("a.csv")) + " --markdown " +
           quoted(d.file("m.md")),
       "need --ref"},
  };
  for (const auto& c : cases) {
    const auto r = runJointkin("-q " + c.args);
    EXPECT_EQ(r.exit_code, 2) << c.args << "\n" << r.err;
    EXPECT_NE(r.err.find(c.needle), std::string::npos) << c.args << "\n" << r.err;
    EXPECT_TRUE(r.out.empty()) << c.args;
    EXPECT_FALSE(test::fs::exists(d.file("a.csv"))) << c.args;
    EXPECT_FALSE(test::fs::exists(d.file("m.md"))) << c.args;
  }
  EXPECT_EQ(test::readText(trial), before) << "the input is untouched";
}

// The offline filter honours --static-seconds (it was only read --online).
TEST(Cli, OfflineFilterHonoursStaticSeconds) {
  TempDir d;
  const std::string trial = quoted(test::sourcePath("sample_data/sim_gait.csv"));
  auto bias = [&](const std::string& secs) {
    const auto r = runJointkin("-q filter " + trial + " -o " + quoted(d.file("a.csv")) +
                               " --report " + quoted(d.file("a.json")) + " --static-seconds " +
                               secs);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    return json::parseFile(d.file("a.json")).at("preprocess").at("gyr_bias1").get<Vec3>();
  };
  EXPECT_GT((bias("1") - bias("4")).norm(), 0.0);
}

}  // namespace
}  // namespace jointkin
