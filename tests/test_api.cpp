// The public API (jointkin/jointkin.hpp): trials from arrays, smooth(),
// filter(), filterStream() -- the same numbers as the CLI's code path.
#include <sstream>

#include "jointkin/jointkin.hpp"
#include "test_util.hpp"

namespace jointkin {
namespace {

struct Arrays {
  std::vector<double> t, acc1, gyr1, acc2, gyr2;
};

Arrays toArrays(const ImuTrial& tr) {
  Arrays a;
  a.t = tr.t;
  for (std::size_t k = 0; k < tr.size(); ++k) {
    const auto c = static_cast<Eigen::Index>(k);
    for (int i = 0; i < 3; ++i) {
      a.acc1.push_back(tr.acc1(i, c));
      a.gyr1.push_back(tr.gyr1(i, c));
      a.acc2.push_back(tr.acc2(i, c));
      a.gyr2.push_back(tr.gyr2(i, c));
    }
  }
  return a;
}

ImuTrial fromArrays(const Arrays& a, bool with_t, double rate = 100.0) {
  return trialFromArrays(a.acc1.data(), a.gyr1.data(), a.acc2.data(), a.gyr2.data(), a.t.size(),
                         rate, with_t ? a.t.data() : nullptr, a.t.front());
}

TEST(Api, ArraysGiveTheSameTrialAndAnglesAsTheCsv) {
  const ImuTrial csv = readTrialCsv(test::sourcePath("sample_data/sim_gait.csv"));
  const Arrays a = toArrays(csv);
  const ImuTrial arr = fromArrays(a, true);
  EXPECT_EQ(arr.acc1, csv.acc1);
  EXPECT_EQ(arr.gyr2, csv.gyr2);
  EXPECT_DOUBLE_EQ(arr.rate_hz, csv.rate_hz);
  for (const char* method : {"smooth", "filter"}) {
    EstimateOptions o;
    o.pipeline.method = method;
    const JointAngles x = estimate(csv, o), y = estimate(arr, o);
    ASSERT_EQ(x.q_S1S2.size(), csv.size());
    for (std::size_t k = 0; k < x.q_S1S2.size(); ++k) {
      ASSERT_EQ(x.q_S1S2[k].coeffs(), y.q_S1S2[k].coeffs()) << method << " sample " << k;
    }
    EXPECT_EQ(x.calibration.r1, y.calibration.r1);
    EXPECT_EQ(x.report.at("method"), method);
    EXPECT_EQ(x.angles_deg.size(), csv.size());
    EXPECT_EQ(x.sigma_rad.empty(), std::string(method) == "smooth");
  }
  // Without a time column: t0 + k / rate.
  const ImuTrial gen = fromArrays(a, false);
  EXPECT_NEAR(gen.t.back(), csv.t.back(), 1e-9);
}

TEST(Api, BadArraysNameTheSample) {
  const ImuTrial csv = readTrialCsv(test::sourcePath("sample_data/sim_gait.csv"));
  Arrays a = toArrays(csv);
  a.gyr2[3 * 41 + 2] = std::nan("");
  test::expectInputError([&] { fromArrays(a, true); }, "<arrays>", 42, 0, "'gyr2_z': non-finite");
  a = toArrays(csv);
  a.acc1[3 * 7] = 1e4;
  test::expectInputError([&] { fromArrays(a, true); }, "<arrays>", 8, 0, "accelerometer's range");
  a = toArrays(csv);
  a.t[100] = a.t[99];
  EXPECT_THROW(fromArrays(a, true), InputError);
  a = toArrays(csv);
  EXPECT_THROW(fromArrays(a, false, 0.0), InputError);
  a.t.resize(5);
  EXPECT_THROW(fromArrays(a, false), InputError);
}

TEST(Api, StreamGivesTheOfflineFilterAngles) {
  const std::string path = test::sourcePath("sample_data/sim_gait.csv");
  const ImuTrial trial = readTrialCsv(path);
  // Given r and biases: the same start-up offline and online (without them
  // offline fits the biases on the whole trial, which a stream cannot).
  EstimateOptions o;
  // (The sample's true r and biases, sample_data/sim_gait.json: an r 15-20
  // cm off is refused offline, checkLinkConsistency.)
  o.pipeline.r1 = Vec3(0.119, 0.147, 0.034);
  o.pipeline.r2 = Vec3(-0.077, 0.145, -0.019);
  o.pipeline.acc_bias1 = Vec3(0.02, 0.02, -0.02);
  o.pipeline.acc_bias2 = Vec3(0.02, -0.02, 0.02);
  const JointAngles offline = filter(trial, o);
  std::istringstream in(test::readText(path));
  TrialStreamReader reader(in, "<test>", {});
  StreamFilter sf(o.pipeline.streamOptions(), "<test>");
  std::vector<AngleRow> rows;
  filterStream(reader, sf, [&](const std::vector<AngleRow>& r) {
    rows.insert(rows.end(), r.begin(), r.end());
  });
  ASSERT_EQ(rows.size(), offline.q_S1S2.size());
  for (std::size_t k = 0; k < rows.size(); ++k) {
    ASSERT_EQ(rows[k].q_S1S2.coeffs(), offline.q_S1S2[k].coeffs()) << k;
  }
}

TEST(Api, AStillStartLongerThanTheTrialIsABadSetting) {
  const ImuTrial trial = readTrialCsv(test::sourcePath("sample_data/sim_gait.csv"));
  EstimateOptions o;
  o.still_s = 1000.0;
  try {
    smooth(trial, o);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_TRUE(e.isBadSetting());
    EXPECT_EQ(e.setting(), Setting::StaticSeconds);
  }
}

TEST(Api, SettingsAreCheckedBeforeAnyComputation) {
  const ImuTrial trial = readTrialCsv(test::sourcePath("sample_data/sim_gait.csv"));
  auto rejects = [&](const EstimateOptions& o, const std::string& what) {
    try {
      smooth(trial, o);
      ADD_FAILURE() << "accepted: " << what;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  auto with = [](auto set) {
    EstimateOptions o;
    set(o);
    return o;
  };
  const EstimateOptions defaults;
  EXPECT_NO_THROW(checkEstimateOptions(defaults));
  rejects(with([](EstimateOptions& o) { o.pipeline.r1 = Vec3(0.1, 0, 0); }), "give both r1 and r2");
  rejects(with([](EstimateOptions& o) {
            o.pipeline.r1 = Vec3(0.1, 0, 0);
            o.pipeline.r2 = Vec3(3.0, 0, 0);
          }),
          "r2: must be three finite numbers of length at most 2 m");
  rejects(with([](EstimateOptions& o) { o.pipeline.acc_bias1 = o.pipeline.acc_bias2 = Vec3(0, 0, NAN); }),
          "acc_bias1: must be three finite numbers");
  rejects(with([](EstimateOptions& o) { o.pipeline.smoother.loss = "l1"; }), "loss: unknown loss 'l1'");
  rejects(with([](EstimateOptions& o) { o.pipeline.smoother.max_iterations = 0; }),
          "max_iterations: must be positive");
  rejects(with([](EstimateOptions& o) { o.pipeline.filter.link_sigma = -1.0; }),
          "filter_link_sigma: must be positive");
  rejects(with([](EstimateOptions& o) { o.pipeline.derivative.lowpass_hz = -3.0; }),
          "lowpass: auto (-1), off (0)");
  rejects(with([](EstimateOptions& o) { o.still_s = -1.0; }), "static_s: must be >= 0 s");
}

TEST(Api, RowsFromArraysAreCheckedLikeTheReaders) {
  const double ok[3] = {0.0, 0.0, 9.81}, bad[3] = {0.0, 1e4, 0.0}, nan[3] = {0.0, NAN, 0.0};
  const TrialRow r = rowFromArrays(0.5, ok, ok, ok, ok, 7, "<s>");
  EXPECT_EQ(r.acc2, Vec3(0.0, 0.0, 9.81));
  EXPECT_EQ(r.line, 7);
  test::expectInputError([&] { rowFromArrays(0.5, ok, bad, ok, ok, 7, "<s>"); }, "<s>", 7, 0,
                         "'gyr1_y': 10000 is beyond any gyroscope's range");
  test::expectInputError([&] { rowFromArrays(0.5, ok, ok, ok, nan, 7, "<s>"); }, "<s>", 7, 0,
                         "'gyr2_y': non-finite");
  test::expectInputError([&] { rowFromArrays(NAN, ok, ok, ok, ok, 7, "<s>"); }, "<s>", 7, 0,
                         "time stamp is not finite");
}

}  // namespace
}  // namespace jointkin
