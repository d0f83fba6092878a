// jointkin batch: discovery, parallel runs, failures, summaries, re-runs.
#include <sstream>

#include "jointkin/batch/study.hpp"
#include "jointkin/io/angles_csv.hpp"
#include "test_util.hpp"

namespace jointkin {
namespace {

namespace fs = std::filesystem;

std::string q(const std::string& s) { return "'" + s + "'"; }

/// A study: s01/walk (simulated, with reference), s02/still-broken (truncated).
void makeStudy(const test::TempDir& d) {
  fs::create_directories(d.path() / "s01");
  fs::create_directories(d.path() / "s02");
  const auto s = sim::simulate(test::simOptions("gait", 20, "good", 9));
  sim::writeSimulation(s, d.file("s01/walk"));
  test::writeText(d.file("s02/broken.csv"),
                  "t,acc1_x,acc1_y,acc1_z,gyr1_x,gyr1_y,gyr1_z,acc2_x,acc2_y,acc2_z,gyr2_x,gyr2_y,"
                  "gyr2_z\n0,1,2,3\n");
  test::writeText(d.file("s02/notes.csv"), "a,b\n1,2\n");  // not a trial
}

TEST(Batch, FindsTrialsAndSkipsOthers) {
  test::TempDir d;
  makeStudy(d);
  const auto trials = findStudyTrials(d.path());
  ASSERT_EQ(trials.size(), 2u);
  EXPECT_EQ(trials[0].subject, "s01");
  EXPECT_EQ(trials[0].name, "walk");
  EXPECT_FALSE(trials[0].ref.empty());
  EXPECT_EQ(trials[1].name, "broken");
  EXPECT_TRUE(trials[1].ref.empty());
}

TEST(Batch, RunsRecordsFailuresAndSummarises) {
  test::TempDir d;
  makeStudy(d);
  const std::string out = d.file("out");
  auto r = test::runJointkin("batch '" + d.path().string() + "' -o '" + out + "' --jobs 2");
  EXPECT_EQ(r.exit_code, 1) << r.err;  // one trial failed
  const std::string csv = test::readText(out + "/summary.csv");
  EXPECT_NE(csv.find("s01,walk,2000,20,smooth,"), std::string::npos) << csv;
  EXPECT_NE(csv.find("s02,broken,"), std::string::npos);
  EXPECT_NE(csv.find("failed: "), std::string::npos);
  EXPECT_NE(csv.find("truncated row"), std::string::npos);
  EXPECT_TRUE(fs::exists(out + "/s01/walk_smooth.csv"));
  EXPECT_TRUE(fs::exists(out + "/s01/walk_smooth.json"));
  EXPECT_TRUE(fs::exists(out + "/s02/broken_smooth.log"));  // kept for the failed trial
  EXPECT_NE(test::readText(out + "/summary.md").find("1 failed"), std::string::npos);
  // A re-run leaves up-to-date outputs alone; --force redoes them.
  const auto before = fs::last_write_time(out + "/s01/walk_smooth.csv");
  r = test::runJointkin("batch '" + d.path().string() + "' -o '" + out + "'");
  EXPECT_EQ(fs::last_write_time(out + "/s01/walk_smooth.csv"), before);
  r = test::runJointkin("batch '" + d.path().string() + "' -o '" + out + "' --force");
  EXPECT_NE(fs::last_write_time(out + "/s01/walk_smooth.csv"), before);
  // --summarize rebuilds the tables from the reports alone.
  fs::remove(out + "/summary.csv");
  r = test::runJointkin("batch '" + d.path().string() + "' --summarize '" + out + "'");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(test::readText(out + "/summary.csv").find("s01,walk,"), std::string::npos);
}

// Issue 12, rows 1, 15, 16: a corrupt or stale report is a failed row, not a
// crash or an "ok"; CSVs that look like trials but are not complete are
// failed rows, not silently skipped.
TEST(Batch, CorruptStaleAndIncompleteAreFailedRows) {
  test::TempDir d;
  fs::create_directories(d.path() / "s1");
  const auto s = sim::simulate(test::simOptions("gait", 20, "good", 9));
  sim::writeSimulation(s, d.file("s1/a"));
  sim::writeSimulation(s, d.file("s1/b"));
  const std::string out = d.file("out");
  const std::string study = "'" + d.path().string() + "' -o '" + out + "' --method filter -j 2";
  auto r = test::runJointkin("-q batch " + study);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  // An empty report: with -j 2 the batch went down with "terminate called".
  test::writeText(out + "/s1/b_filter.json", "");
  r = test::runJointkin("-q batch '" + d.path().string() + "' --summarize '" + out +
                        "' --method filter");
  EXPECT_EQ(r.exit_code, 1) << r.err;
  std::string csv = test::readText(out + "/summary.csv");
  EXPECT_NE(csv.find("s1,a,2000,20,filter,"), std::string::npos) << csv;
  EXPECT_NE(csv.find("unreadable report"), std::string::npos) << csv;
  // A run (here -j 2) redoes the trial whose report is unreadable.
  r = test::runJointkin("-q batch " + study);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(test::readText(out + "/summary.csv").find("s1,b,2000,20,filter,"), std::string::npos);
  test::writeText(out + "/s1/b_filter.json", "{");
  // A trial that breaks after a good run: its old outputs go, the row fails.
  test::writeText(d.file("s1/b.csv"), test::readText(d.file("s1/b.csv")) + "1,2,3\n");
  r = test::runJointkin("-q batch " + study);
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_FALSE(fs::exists(out + "/s1/b_filter.csv"));
  EXPECT_FALSE(fs::exists(out + "/s1/b_filter.json"));
  csv = test::readText(out + "/summary.csv");
  EXPECT_NE(csv.find("s1,b,"), std::string::npos) << csv;
  EXPECT_NE(csv.find("failed: "), std::string::npos) << csv;
  // Incomplete look-alikes.
  test::writeText(d.file("s1/c.csv"), "t,acc1_x,acc1_y,acc1_z,gyr1_x,gyr1_y,gyr1_z\n0,1,2,3,4,5,6\n");
  test::writeText(d.file("s1/e.csv"), "");
  test::writeText(d.file("s1/u.csv"), "T,ACC1_X,ACC1_Y,ACC1_Z,GYR1_X,GYR1_Y,GYR1_Z,ACC2_X,ACC2_Y,"
                                      "ACC2_Z,GYR2_X,GYR2_Y,GYR2_Z\n");
  test::writeText(d.file("s1/notes.csv"), "name,value\nx,1\n");  // not a trial at all
  const auto trials = findStudyTrials(d.path() / "s1");
  ASSERT_EQ(trials.size(), 5u);
  EXPECT_NE(trials[2].problem.find("no column acc2_x"), std::string::npos) << trials[2].problem;
  EXPECT_NE(trials[3].problem.find("empty file"), std::string::npos) << trials[3].problem;
  EXPECT_NE(trials[4].problem.find("case-sensitive"), std::string::npos) << trials[4].problem;
  r = test::runJointkin("-q batch " + study);
  csv = test::readText(out + "/summary.csv");
  EXPECT_NE(csv.find("s1,c,"), std::string::npos) << csv;
  EXPECT_NE(csv.find("s1,e,"), std::string::npos) << csv;
  EXPECT_NE(csv.find("s1,u,"), std::string::npos) << csv;
  EXPECT_EQ(csv.find("notes"), std::string::npos) << csv;
}

TEST(Batch, ListPrintsOneTrialPerLine) {
  test::TempDir d;
  makeStudy(d);
  const auto r = test::runJointkin("batch '" + d.path().string() + "' --list");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 2);
  EXPECT_NE(r.out.find("s01/walk.csv"), std::string::npos);
}

// What a scheduler's tasks use (scripts/slurm_array.sh): --list --pending
// --sizes lists what a run would do with each trial's data lines and
// sensors; --trial runs one trial as the batch would, writing no summary;
// --summarize then gives the rows a whole batch gives, a failure's reason
// from its log included.
TEST(Batch, OneTrialAtATimeGivesTheBatchsRows) {
  test::TempDir d;
  makeStudy(d);
  const std::string study = q(d.path().string()), out = d.file("out"), whole = d.file("whole");
  auto r = test::runJointkin("batch " + study + " -o " + q(out) + " --list --pending --sizes");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("s01/walk.csv\t2000\t2\n"), std::string::npos) << r.out;
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 2) << r.out;
  for (const char* t : {"s01/walk.csv", "s02/broken.csv"}) {
    r = test::runJointkin("-q batch " + study + " -o " + q(out) + " --trial " + q(d.file(t)));
    EXPECT_EQ(r.exit_code, std::string(t) == "s01/walk.csv" ? 0 : 1) << t << ": " << r.err;
  }
  EXPECT_FALSE(fs::exists(out + "/summary.csv"));  // the summary is not a task's
  // Done: only the failed trial is pending.
  r = test::runJointkin("batch " + study + " -o " + q(out) + " --list --pending");
  EXPECT_EQ(r.out.find("s01/walk.csv"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("s02/broken.csv"), std::string::npos) << r.out;
  r = test::runJointkin("-q batch " + study + " --summarize " + q(out));
  EXPECT_EQ(r.exit_code, 1);
  test::runJointkin("-q batch " + study + " -o " + q(whole) + " -j 1");
  const auto noWall = [](const std::string& csv) {  // the summary without its wall_s column
    std::string o;
    std::istringstream in(csv);
    for (std::string line; std::getline(in, line);) {
      std::vector<std::string> f;
      std::string cell;
      std::istringstream l(line);
      while (std::getline(l, cell, ',')) f.push_back(cell);
      for (std::size_t k = 0; k < f.size(); ++k) {
        if (k != 5) o += f[k] + ",";
      }
      o += "\n";
    }
    return o;
  };
  const std::string a = test::readText(out + "/summary.csv"), b = test::readText(whole + "/summary.csv");
  EXPECT_NE(a.find("truncated row"), std::string::npos) << a;  // the reason, from the log
  EXPECT_EQ(noWall(a), noWall(b));
  // Not a trial of the study; flags that need --list.
  r = test::runJointkin("batch " + study + " -o " + q(out) + " --trial " + q(d.file("s02/notes.csv")));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--trial: not a trial of the study"), std::string::npos) << r.err;
  r = test::runJointkin("batch " + study + " --pending");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--pending"), std::string::npos) << r.err;
  r = test::runJointkin("batch " + study + " -o " + q(out) + " --threads 0");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--threads"), std::string::npos) << r.err;
}

// Paired recordings: s01/walk1_thigh.csv + walk1_shank.csv (+ walk1_ref.csv),
// s02/run_thigh.csv without its partner.
TEST(Batch, PairedRecordingsByTag) {
  test::TempDir d;
  fs::create_directories(d.path() / "s01");
  fs::create_directories(d.path() / "s02");
  const auto s = sim::simulate(test::simOptions("gait", 30, "good", 10));
  sim::writeSimulation(s, d.file("sim"));
  test::writeSensor(s.trial, 1, d.file("s01/walk1_thigh.csv"));
  test::writeSensor(s.trial, 2, d.file("s01/walk1_shank.csv"));
  fs::copy_file(d.file("sim_ref.csv"), d.file("s01/walk1_ref.csv"));
  test::writeSensor(s.trial, 1, d.file("s02/run_thigh.csv"));
  test::writeText(d.file("s02/thigh_notes.json"), "{}");  // not a recording

  const auto pairs = findStudyPairs(d.path(), "thigh", "shank");
  ASSERT_EQ(pairs.size(), 2u);
  EXPECT_EQ(pairs[0].name, "walk1");
  EXPECT_EQ(pairs[0].imu2.filename(), "walk1_shank.csv");
  EXPECT_FALSE(pairs[0].ref.empty());
  EXPECT_TRUE(pairs[0].problem.empty());
  EXPECT_EQ(pairs[1].name, "run");
  EXPECT_NE(pairs[1].problem.find("no sensor-2 file"), std::string::npos);

  const std::string out = d.file("out");
  const auto r = test::runJointkin("batch '" + d.path().string() + "' -o '" + out +
                                   "' --method filter --imu1-tag thigh --imu2-tag shank");
  EXPECT_EQ(r.exit_code, 1) << r.err;  // s02 has no partner
  const std::string csv = test::readText(out + "/summary.csv");
  EXPECT_NE(csv.find("s01,walk1,3000,30,filter,"), std::string::npos) << csv;
  EXPECT_NE(csv.find("s02,run,"), std::string::npos);
  EXPECT_NE(csv.find("no sensor-2 file"), std::string::npos);
  EXPECT_TRUE(fs::exists(out + "/s01/walk1_filter.csv"));
  // The same angles as the trial CSV gives (its numbers are printed with fewer digits).
  ASSERT_EQ(test::runJointkin("-q filter '" + d.file("sim.csv") + "' -o '" + d.file("w.csv") + "'")
                .exit_code,
            0);
  const AnglesTable w = readAnglesCsv(d.file("w.csv"));
  const AnglesTable b = readAnglesCsv(out + "/s01/walk1_filter.csv");
  ASSERT_EQ(w.t.size(), b.t.size());
  double worst = 0.0;
  for (std::size_t k = 0; k < w.t.size(); ++k) {
    worst = std::max(worst, test::angleDeg(w.q_S1S2[k], b.q_S1S2[k]));
  }
  EXPECT_LT(worst, 0.01);
  // The s01 row has metrics against its reference (rmse_x_deg, the 7th field, is set).
  const auto row = csv.substr(csv.find("s01,walk1,"),
                              csv.find('\n', csv.find("s01,walk1,")) - csv.find("s01,walk1,"));
  std::vector<std::string> fields;
  for (std::size_t a = 0, b; a <= row.size(); a = b + 1) {
    b = std::min(row.find(',', a), row.size());
    fields.push_back(row.substr(a, b - a));
  }
  ASSERT_GE(fields.size(), 12u) << row;
  EXPECT_FALSE(fields[6].empty()) << row;
  EXPECT_EQ(fields[11], "ok") << row;
}

}  // namespace
}  // namespace jointkin
