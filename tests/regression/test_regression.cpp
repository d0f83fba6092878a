// CI regression on reference trials: smooth and filter on the sets of
// tests/regression/expected.json (kept in the repository with their
// attribution, so a clone without ../shared passes), compared with the stored
// metrics; a metric worse than stored by more than the tolerance fails.
// Regenerate the file with scripts/update_regression.py after an intended change.
#include "../test_util.hpp"
#include "jointkin/estimation/pipeline.hpp"
#include "jointkin/evaluation/evaluate.hpp"
#include "jointkin/io/json_file.hpp"
#include "jointkin/io/reference_csv.hpp"
#include "jointkin/io/trial_csv.hpp"

namespace jointkin {
namespace {

double packageScore(const std::vector<Quat>& q, const std::string& ref_path) {
  std::ifstream in(ref_path);
  std::string line;
  std::getline(in, line);
  std::vector<Quat> ref;
  while (std::getline(in, line)) {
    double v[9];
    std::sscanf(line.c_str(), "%lf,%lf,%lf,%lf,%lf,%lf,%lf,%lf,%lf", &v[0], &v[1], &v[2], &v[3],
                &v[4], &v[5], &v[6], &v[7], &v[8]);
    ref.push_back(Quat(v[1], v[2], v[3], v[4]).conjugate() * Quat(v[5], v[6], v[7], v[8]));
  }
  double s = 0;
  std::size_t n = 0;
  for (std::size_t k = 0; k + 1 < q.size() && k < ref.size(); ++k) {
    if (!ref[k].coeffs().allFinite()) continue;
    const double a = test::angleDeg(q[k + 1], ref[k]);
    s += a * a;
    ++n;
  }
  return std::sqrt(s / static_cast<double>(n));
}

TEST(Regression, StoredMetricsDoNotGetWorse) {
  const auto expected = json::parseFile(test::sourcePath("tests/regression/expected.json"));
  const double tol = expected.at("tolerance_deg").get<double>();
  ASSERT_GE(expected.at("sets").size(), 8u);
  for (const auto& s : expected.at("sets")) {
    const std::string trial = s.at("trial").get<std::string>(), method = s.at("method").get<std::string>();
    const std::string base = test::sourcePath(trial);
    const ImuTrial tr = readTrialCsv(base + ".csv");
    PipelineOptions p;
    p.method = method;
    AnglesTable est;
    est.t = tr.t;
    est.q_S1S2 = estimateJointAngles(tr, checkTrial(tr), p).relative();
    const Evaluation e = evaluateAngles(est, readReferenceCsv(base + "_ref.csv"));
    const std::string what = trial + " " + method;
    EXPECT_LE(e.error_rms_deg, s.at("error_rms_deg").get<double>() + tol) << what;
    const Vec3 rmse = s.at("rmse_deg").get<Vec3>();
    for (int k = 0; k < 3; ++k) EXPECT_LE(e.rmse_deg[k], rmse[k] + tol) << what << " axis " << k;
    EXPECT_LE(packageScore(est.q_S1S2, base + "_ref.csv"),
              s.at("package_score_deg").get<double>() + tol)
        << what;
  }
}

}  // namespace
}  // namespace jointkin
