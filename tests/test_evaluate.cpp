// Evaluation against a reference: constant misalignments (paper eq. 11),
// metrics, occlusions, time shift, rates, the CLI.
#include "jointkin/error.hpp"
#include "jointkin/estimation/pipeline.hpp"
#include "jointkin/evaluation/cycles.hpp"
#include "jointkin/evaluation/evaluate.hpp"
#include "jointkin/io/json_file.hpp"
#include "test_util.hpp"

namespace jointkin {
namespace {

constexpr double kTolMisalignmentDeg = 0.1;

struct Case {
  sim::Simulation sim;
  Reference ref;
  AnglesTable truth;
};

Case makeCase(unsigned long long seed = 3, double duration_s = 120,
              const std::string& motion = "gait") {
  Case c{sim::simulate(test::simOptions(motion, duration_s, "good", seed)), {}, {}};
  const auto& s = c.sim;
  c.ref.source = "sim";
  c.ref.t = s.trial.t;
  c.ref.q_BR1 = s.q_BR1;
  c.ref.q_BR2 = s.q_BR2;
  c.ref.valid.assign(s.trial.size(), 1);
  c.truth.t = s.trial.t;
  for (std::size_t k = 0; k < s.trial.size(); ++k) c.truth.q_S1S2.push_back(s.q_S1S2(k));
  return c;
}

TEST(Evaluate, RecoversTheMisalignmentsFromTheTruth) {
  const Case c = makeCase();
  const Evaluation e = evaluateAngles(c.truth, c.ref);
  EXPECT_LT(test::angleDeg(e.misalignment.q_S1R1, c.sim.q_S1R1), 1e-6);
  EXPECT_LT(test::angleDeg(e.misalignment.q_S2R2, c.sim.q_S2R2), 1e-6);
  EXPECT_LT(e.error_rms_deg, 1e-5);
  EXPECT_EQ(e.shift, 0);
  EXPECT_GT(e.r2.minCoeff(), 0.999999);
  EXPECT_NEAR(e.olp_slope[0], 1.0, 1e-6);
}

// With the smoother's estimate of a 3-D motion: misalignments within 0.1 deg,
// and the aligned error equals the error against the truth within 0.1 deg.
// (When the joint turns about one axis only, as a near-hinge knee in gait,
// turning both misalignments about that axis leaves eq. 11 unchanged: they
// are then not determined along it, although the aligned error still is.)
TEST(Evaluate, MisalignmentsAndErrorFromTheSmoother) {
  const Case c = makeCase(4, 300, "arbitrary");
  PipelineOptions p;
  const auto res = estimateJointAngles(c.sim.trial, checkTrial(c.sim.trial), p);
  AnglesTable est;
  est.t = c.sim.trial.t;
  est.q_S1S2 = res.relative();
  const Evaluation e = evaluateAngles(est, c.ref);
  EXPECT_LT(test::angleDeg(e.misalignment.q_S1R1, c.sim.q_S1R1), kTolMisalignmentDeg);
  EXPECT_LT(test::angleDeg(e.misalignment.q_S2R2, c.sim.q_S2R2), kTolMisalignmentDeg);
  double sum = 0;
  for (std::size_t k = 0; k < est.t.size(); ++k) {
    sum += std::pow(test::angleDeg(est.q_S1S2[k], c.sim.q_S1S2(k)), 2);
  }
  const double truth_rms = std::sqrt(sum / static_cast<double>(est.t.size()));
  EXPECT_NEAR(e.error_rms_deg, truth_rms, 0.1);
}

TEST(Evaluate, OccludedSamplesAreSkippedAndCounted) {
  Case c = makeCase();
  for (std::size_t k = 2000; k < 3200; ++k) c.ref.valid[k] = 0;
  const Evaluation e = evaluateAngles(c.truth, c.ref);
  EXPECT_EQ(e.occluded, 1200u);
  EXPECT_EQ(e.used, c.truth.t.size() - 1200);
  EXPECT_LT(e.error_rms_deg, 1e-5);
}

TEST(Evaluate, ReferenceGlitchesAreCounted) {
  Case c = makeCase();
  EXPECT_EQ(evaluateAngles(c.truth, c.ref).reference_jumps, 0u);
  c.ref.q_BR1[5000] = quatExp(Vec3(1.5, 0, 0)) * c.ref.q_BR1[5000];  // one sample off by 86 deg
  EXPECT_EQ(evaluateAngles(c.truth, c.ref).reference_jumps, 2u);     // into it and out of it
}

// A marker swap turns a reference body by tens of degrees for a few
// samples; the sensor's gyro does not: findReferenceGlitches finds exactly
// those samples, and none on a clean reference (good and consumer-grade
// gyros, their biases uncorrected).
TEST(Evaluate, ReferenceGlitchesAreWhatTheGyroContradicts) {
  Case c = makeCase();
  EXPECT_TRUE(findReferenceGlitches(c.ref, c.sim.trial).samples.empty());
  const auto consumer = sim::simulate(test::simOptions("gait", 120, "consumer", 6));
  Reference cr;
  cr.t = consumer.trial.t;
  cr.q_BR1 = consumer.q_BR1;
  cr.q_BR2 = consumer.q_BR2;
  cr.valid.assign(cr.t.size(), 1);
  EXPECT_TRUE(findReferenceGlitches(cr, consumer.trial).samples.empty());
  for (std::size_t k = 5000; k < 5005; ++k) c.ref.q_BR2[k] = quatExp(Vec3(0, 0.6, 0)) * c.ref.q_BR2[k];
  c.ref.valid[7000] = 0;  // an occlusion starts the comparison again after it
  const ReferenceGlitches g = findReferenceGlitches(c.ref, c.sim.trial);
  EXPECT_EQ(g.samples, (std::vector<std::size_t>{5000, 5001, 5002, 5003, 5004}));
  ASSERT_EQ(g.t.size(), 5u);
  EXPECT_DOUBLE_EQ(g.t[0], c.ref.t[5000]);
}

TEST(Evaluate, NoAlignScoresTheRawReference) {
  const Case c = makeCase();
  EvaluationOptions o;
  o.align = false;
  const Evaluation e = evaluateAngles(c.truth, c.ref, o);
  // Both bodies are misaligned by 3 deg: the raw error is of that order.
  EXPECT_GT(e.error_rms_deg, 1.0);
  EXPECT_LT(e.error_rms_deg, 6.1);
}

TEST(Evaluate, FindsATimeShift) {
  Case c = makeCase();
  AnglesTable shifted = c.truth;  // estimate[t + 2] = truth[t]
  for (std::size_t k = shifted.q_S1S2.size() - 1; k >= 2; --k)
    shifted.q_S1S2[k] = shifted.q_S1S2[k - 2];
  const Evaluation e = evaluateAngles(shifted, c.ref);
  EXPECT_EQ(e.shift, 2);
  EXPECT_LT(e.error_rms_deg, 1e-5);
}

// A reference on a clock of its own, 0.4 samples behind the estimate's:
// the whole-sample search leaves the error of that offset; the sub-sample
// search finds it (to a few hundredths of a sample) and removes most of it.
TEST(Evaluate, SubSampleShiftFindsAnOffsetBetweenClocks) {
  Case c = makeCase(3, 60);
  AnglesTable est = c.truth;  // estimate[t + 2.4] = truth[t]
  const std::size_t n = est.q_S1S2.size();
  for (std::size_t k = n - 1; k >= 3; --k) {
    est.q_S1S2[k] = c.truth.q_S1S2[k - 3].slerp(0.6, c.truth.q_S1S2[k - 2]);
  }
  const Evaluation whole = evaluateAngles(est, c.ref);
  EvaluationOptions o;
  o.sub_sample_shift = true;
  const Evaluation sub = evaluateAngles(est, c.ref, o);
  EXPECT_FALSE(whole.sub_sample);
  EXPECT_TRUE(sub.sub_sample);
  EXPECT_EQ(whole.shift, 2);
  EXPECT_NEAR(sub.shift_samples, 2.4, 0.03);
  EXPECT_GT(whole.error_rms_deg, 0.05);  // 0.4 samples of gait at 100 Hz
  EXPECT_LT(sub.error_rms_deg, 0.25 * whole.error_rms_deg);
  EXPECT_TRUE(evaluationJson(sub, o.euler).contains("time_shift_sub_sample"));
  EXPECT_FALSE(evaluationJson(whole, o.euler).contains("time_shift_sub_sample"));
}

// Two clocks that drift apart (a reference 250 ppm slower, 1.5 samples
// behind at the middle): a constant shift leaves the drift's error at both
// ends; --clock-rate finds the rate (to a few ppm) and the shift, and the
// error falls to the interpolation's.
TEST(Evaluate, ClockRateFindsClocksThatDriftApart) {
  Case c = makeCase(3, 120);
  const std::size_t n = c.truth.q_S1S2.size();
  const double rate = -250e-6, shift = 1.5, mid = 0.5 * static_cast<double>(n);
  AnglesTable est = c.truth;  // estimate[k + shift + rate (k - mid)] = truth[k]
  for (std::size_t j = 0; j < n; ++j) {
    // k with k + shift + rate (k - mid) = j
    const double k = (static_cast<double>(j) - shift + rate * mid) / (1.0 + rate);
    const double kf = std::clamp(k, 0.0, static_cast<double>(n - 1) - 1e-9);
    const auto k0 = static_cast<std::size_t>(std::floor(kf));
    est.q_S1S2[j] = c.truth.q_S1S2[k0].slerp(kf - static_cast<double>(k0), c.truth.q_S1S2[k0 + 1]);
  }
  EvaluationOptions o;
  o.sub_sample_shift = true;
  const Evaluation constant = evaluateAngles(est, c.ref, o);
  o.clock_rate = true;
  const Evaluation fitted = evaluateAngles(est, c.ref, o);
  EXPECT_FALSE(constant.clock_rate.has_value());
  ASSERT_TRUE(fitted.clock_rate.has_value());
  EXPECT_NEAR(*fitted.clock_rate, rate, 5e-6);
  EXPECT_NEAR(fitted.shift_samples, shift, 0.03);
  EXPECT_GT(constant.error_rms_deg, 0.1);  // up to 1.5 samples of gait at 100 Hz at the ends
  EXPECT_LT(fitted.error_rms_deg, 0.2 * constant.error_rms_deg);
  const Json j = evaluationJson(fitted, o.euler);
  ASSERT_TRUE(j.contains("clock_rate_ppm"));
  EXPECT_NEAR(j["clock_rate_ppm"].get<double>(), -250.0, 5.0);
  EXPECT_FALSE(evaluationJson(constant, o.euler).contains("clock_rate_ppm"));
  // Clocks that tick together: the rate found is near zero.
  const Evaluation same = evaluateAngles(c.truth, c.ref, o);
  ASSERT_TRUE(same.clock_rate.has_value());
  EXPECT_LT(std::abs(*same.clock_rate), 2e-6);
  EXPECT_LT(same.error_rms_deg, 1e-3);
}

TEST(Evaluate, ReferenceAtAnotherRateIsInterpolated) {
  Case c = makeCase();
  Reference half;  // every other sample: 50 Hz against the 100 Hz estimate
  for (std::size_t k = 0; k < c.ref.size(); k += 2) {
    half.t.push_back(c.ref.t[k]);
    half.q_BR1.push_back(c.ref.q_BR1[k]);
    half.q_BR2.push_back(c.ref.q_BR2[k]);
    half.valid.push_back(1);
  }
  const Evaluation e = evaluateAngles(c.truth, half);
  EXPECT_LT(test::angleDeg(e.misalignment.q_S1R1, c.sim.q_S1R1), kTolMisalignmentDeg);
  EXPECT_LT(e.error_rms_deg, 0.2);  // slerp between samples 20 ms apart during gait
}

// A chain's reference: one body per NAME_q_w..z group (other columns
// ignored), occlusion per body, and bad cells named by file, line, column.
TEST(Evaluate, ChainReferenceBodiesAndBadCells) {
  test::TempDir d;
  const std::string good =
      "t,a_q_w,a_q_x,a_q_y,a_q_z,note,b_q_w,b_q_x,b_q_y,b_q_z\n"
      "0,1,0,0,0,x,1,0,0,0\n"
      "0.01,1,0,0,0,x,,,,\n"
      "0.02,0,0,0,2,x,0.5,0.5,0.5,0.5\n";
  test::writeText(d.file("ref.csv"), good);
  const ChainReference r = readChainReferenceCsv(d.file("ref.csv"));
  ASSERT_EQ(r.names, (std::vector<std::string>{"a", "b"}));
  EXPECT_EQ(r.valid[0], (std::vector<char>{1, 1, 1}));
  EXPECT_EQ(r.valid[1], (std::vector<char>{1, 0, 1}));
  EXPECT_NEAR(r.q_BR[0][2].z(), 1.0, 1e-12);  // normalised
  EXPECT_EQ(r.find("b"), 1u);
  EXPECT_EQ(r.find("c"), 2u);
  const Reference ab = r.pair(0, 1);
  EXPECT_EQ(ab.valid, (std::vector<char>{1, 0, 1}));
  EXPECT_NEAR(ab.q_BR2[2].x(), 0.5, 1e-12);
  const std::vector<std::pair<std::string, std::string>> bad = {
      {"t,a_q_w,a_q_x,a_q_y,a_q_z\n0,1,0,zero,0\n", "ref.csv:2:4: column 'a_q_y': not a number"},
      {"t,a_q_w,a_q_x,a_q_z\n0,1,0,0\n", "ref.csv:1: missing column 'a_q_y'"},
      {"t,q1_w,q1_x,q1_y,q1_z\n0,1,0,0,0\n", "ref.csv:1: no reference body in the header"},
      {"t,a_q_w,a_q_x,a_q_y,a_q_z\n0,1,0,0,0\n0,1,0,0,0\n", "ref.csv:3:1: time is not strictly increasing"},
      {"t,a_q_w,a_q_x,a_q_y,a_q_z\n", "no data rows"}};
  for (const auto& [text, says] : bad) {
    test::writeText(d.file("ref.csv"), text);
    try {
      readChainReferenceCsv(d.file("ref.csv"));
      ADD_FAILURE() << "accepted: " << text;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(says), std::string::npos) << e.what();
    }
  }
}

TEST(EvaluateCli, ReportAndErrors) {
  test::TempDir d;
  const auto s = sim::simulate(test::simOptions("arbitrary", 20, "good", 5));
  sim::writeSimulation(s, d.file("a"));
  auto r = test::runJointkin("-q evaluate '" + d.file("a_truth.csv") + "' --ref '" +
                             d.file("a_ref.csv") + "'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = json::parse(r.out);
  for (const char* k : {"rmse_deg", "error_angle_deg", "r2_coefficient", "q_S1R1", "q_S2R2",
                        "reference_samples_used"}) {
    EXPECT_TRUE(j.contains(k)) << k;
  }
  EXPECT_LT(test::angleDeg(json::toQuat(j.at("q_S1R1")), s.q_S1R1), kTolMisalignmentDeg);
  // Angles and reference from pipes (read once, row by row: the readers
  // other than the trial CSV's are on the shared line splitter for this).
  auto piped = test::runJointkin("-q evaluate /dev/stdin --ref '" + d.file("a_ref.csv") + "'",
                                 d.file("a_truth.csv"));
  EXPECT_EQ(piped.exit_code, 0) << piped.err;
  EXPECT_EQ(json::parse(piped.out).at("error_angle_deg"), j.at("error_angle_deg")) << piped.out;
  piped = test::runJointkin("-q evaluate '" + d.file("a_truth.csv") + "' --ref /dev/stdin",
                            d.file("a_ref.csv"));
  EXPECT_EQ(piped.exit_code, 0) << piped.err;
  EXPECT_EQ(json::parse(piped.out).at("error_angle_deg"), j.at("error_angle_deg")) << piped.out;
  r = test::runJointkin("evaluate '" + d.file("a_truth.csv") + "' --ref /nonexistent.csv");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("/nonexistent.csv: cannot open file"), std::string::npos) << r.err;
  // NaN rows in the reference are occlusions, not errors.
  std::string text = test::readText(d.file("a_ref.csv"));
  const std::size_t p = text.find('\n', text.find('\n') + 1);  // end of the first data row
  test::writeText(
      d.file("occ_ref.csv"),
      text.substr(0, p + 1) + "0.005,nan,nan,nan,nan,nan,nan,nan,nan\n" + text.substr(p + 1));
  r = test::runJointkin("-q evaluate '" + d.file("a_truth.csv") + "' --ref '" +
                        d.file("occ_ref.csv") + "'");
  EXPECT_EQ(r.exit_code, 0) << r.err;
}

// Cycles (paper Table I): the truth of the robot's repeated eight has no
// spread across cycles; the smoother's estimate a small one; a movement
// without repetition is an estimation error.
TEST(Cycles, RobotEightIsConsistent) {
  const auto s = sim::simulate(test::simOptions("robot", 90, "good", 2));
  AnglesTable truth;
  truth.t = s.trial.t;
  for (std::size_t k = 0; k < s.trial.size(); ++k) truth.q_S1S2.push_back(s.q_S1S2(k));
  CycleOptions o;
  o.skip_s = 5.0;
  const CycleStats c = analyseCycles(truth, o);
  EXPECT_NEAR(c.period_s, 5.0, 0.02);  // the simulator's cycle at speed 1
  EXPECT_GE(c.cycles, 15u);
  EXPECT_LT(c.max_sigma_deg.maxCoeff(), 1e-6);
  PipelineOptions p;
  AnglesTable est;
  est.t = s.trial.t;
  est.q_S1S2 = estimateJointAngles(s.trial, checkTrial(s.trial), p).relative();
  const CycleStats ce = analyseCycles(est, o);
  EXPECT_EQ(ce.cycles, c.cycles);
  EXPECT_LT(ce.mean_sigma_deg.maxCoeff(), 0.5);
}

TEST(Cycles, NoRepetitionIsAnError) {
  const auto s = sim::simulate(test::simOptions("arbitrary", 30, "ideal", 2));
  AnglesTable a;
  a.t = s.trial.t;
  for (std::size_t k = 0; k < s.trial.size(); ++k) a.q_S1S2.push_back(s.q_S1S2(k));
  CycleOptions o;
  o.min_period_s = 20.0;  // no period that fits three times into the trial
  EXPECT_THROW(analyseCycles(a, o), EstimationError);
}

// smooth --ref --plot: metrics in the report and the three PNGs.
TEST(EvaluateCli, SmoothWithReferenceAndPlots) {
  test::TempDir d;
  const std::string base = test::sourcePath("sample_data/dfjimu/3D_01");
  const auto r = test::runJointkin("-q smooth '" + base + ".csv' -o '" + d.file("a.csv") +
                                   "' --ref '" + base + "_ref.csv' --plot '" + d.file("plots") +
                                   "' --report '" + d.file("r.json") + "'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto rep = json::parseFile(d.file("r.json"));
  const auto& ev = rep.at("evaluation");
  EXPECT_LT(ev.at("error_angle_deg").at("rms").get<double>(), 3.0);
  EXPECT_GT(ev.at("r2_coefficient").at("y").get<double>(), 0.99);
  for (const char* png : {"a_angles.png", "a_error.png", "a_correlation.png"}) {
    EXPECT_GT(test::fs::file_size(d.path() / "plots" / png), 10000u) << png;
  }
  EXPECT_EQ(test::runJointkin("smooth '" + base + ".csv' -o - --plot /tmp/x").exit_code, 2);
}

// smooth --ref leaves the reference's glitches out of the metrics and says
// so; --keep-reference-glitches keeps them (the error then grows).
TEST(EvaluateCli, ReferenceGlitchesAreLeftOut) {
  test::TempDir d;
  sim::Simulation s = sim::simulate(test::simOptions("gait", 60, "good", 8));
  for (std::size_t k = 3000; k < 3004; ++k) s.q_BR1[k] = quatExp(Vec3(1.2, 0, 0)) * s.q_BR1[k];
  sim::writeSimulation(s, d.file("g"));
  const std::string run = "smooth '" + d.file("g.csv") + "' -o '" + d.file("a.csv") + "' --ref '" +
                          d.file("g_ref.csv") + "' --report '" + d.file("r.json") + "'";
  const auto r = test::runJointkin(run);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("4 reference samples"), std::string::npos) << r.err;
  const Json ev = json::parseFile(d.file("r.json")).at("evaluation");
  EXPECT_EQ(ev.at("reference_glitches").at("samples"), 4);
  EXPECT_EQ(ev.at("reference_glitches").at("dropped"), true);
  EXPECT_DOUBLE_EQ(ev.at("reference_glitches").at("t_s").at(0).get<double>(), s.trial.t[3000]);
  const double dropped = ev.at("error_angle_deg").at("rms").get<double>();
  EXPECT_LT(dropped, 0.3);
  ASSERT_EQ(test::runJointkin("-q " + run + " --keep-reference-glitches").exit_code, 0);
  const Json kept = json::parseFile(d.file("r.json")).at("evaluation");
  EXPECT_EQ(kept.at("reference_glitches").at("dropped"), false);
  EXPECT_GT(kept.at("error_angle_deg").at("rms").get<double>(), 5.0 * dropped);
  // evaluate --trial finds them too.
  const auto e = test::runJointkin("-q evaluate '" + d.file("a.csv") + "' --ref '" + d.file("g_ref.csv") +
                                   "' --trial '" + d.file("g.csv") + "'");
  ASSERT_EQ(e.exit_code, 0) << e.err;
  EXPECT_EQ(json::parse(e.out).at("reference_glitches").at("samples"), 4);
  // The trial is an input: never the report; not with --anatomical.
  const std::string before = test::readText(d.file("g.csv"));
  const std::string cmd = "-q evaluate '" + d.file("a.csv") + "' --ref '" + d.file("g_ref.csv") + "' --trial '" + d.file("g.csv") + "'";
  EXPECT_EQ(test::runJointkin(cmd + " --report '" + d.file("g.csv") + "'").exit_code, 2);
  EXPECT_EQ(test::readText(d.file("g.csv")), before);
  EXPECT_EQ(test::runJointkin(cmd + " --anatomical").exit_code, 2);
}

}  // namespace
}  // namespace jointkin
