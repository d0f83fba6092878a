// jointkin batch: discovery, parallel runs, failures, summaries, re-runs.
#include "jointkin/batch/study.hpp"
#include "test_util.hpp"

namespace jointkin {
namespace {

namespace fs = std::filesystem;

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

TEST(Batch, ListPrintsOneTrialPerLine) {
  test::TempDir d;
  makeStudy(d);
  const auto r = test::runJointkin("batch '" + d.path().string() + "' --list");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 2);
  EXPECT_NE(r.out.find("s01/walk.csv"), std::string::npos);
}

}  // namespace
}  // namespace jointkin
