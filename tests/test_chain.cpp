// jointkin tests: chains of N sensors (issue 15): the chain CSV, chain and
// tree specs, the lower-limb simulator, the chain smoother (two sensors as
// its special case) and the CLI.
#include <gtest/gtest.h>

#include "jointkin/batch/study.hpp"
#include "jointkin/chain/chain_estimator.hpp"
#include "jointkin/estimation/pipeline.hpp"
#include "jointkin/io/angles_csv.hpp"
#include "jointkin/io/chain_csv.hpp"
#include "jointkin/io/opensim.hpp"
#include "jointkin/io/text_file.hpp"
#include "jointkin/jointkin.hpp"
#include "jointkin/io/trial_writer.hpp"
#include "jointkin/model/joint_center_accel.hpp"
#include "jointkin/simulate/motion.hpp"
#include "chain_test_util.hpp"

namespace jointkin {
namespace {

using test::TempDir;


TEST(ChainSpec, ChainAndTreeAreCheckedAndOrderedParentsFirst) {
  const std::vector<std::string> names = {"pelvis", "thigh_l", "thigh_r", "shank_l", "shank_r"};
  const ChainSpec tree = orderTree({{1, 3}, {0, 2}, {2, 4}, {0, 1}}, 5, names, "tree");
  ASSERT_EQ(tree.joints.size(), 4u);
  EXPECT_EQ(tree.root, 0u);
  // Every parent is the root or an earlier joint's child.
  std::vector<std::size_t> known = {tree.root};
  for (const auto& j : tree.joints) {
    EXPECT_NE(std::find(known.begin(), known.end(), j.parent), known.end());
    known.push_back(j.child);
  }
  EXPECT_THROW(parseChain("pelvis,thigh_l", names, "--chain"), InputError);  // leaves sensors out
  EXPECT_THROW(parseChain("pelvis,knee", {"pelvis", "thigh"}, "--chain"), InputError);
  EXPECT_THROW(parseChain("pelvis,pelvis", {"pelvis", "thigh"}, "--chain"), InputError);
  EXPECT_THROW(orderTree({{0, 1}, {2, 1}}, 3, {"a", "b", "c"}, "t"), InputError);  // two parents
  EXPECT_THROW(orderTree({{0, 1}, {1, 0}}, 2, {"a", "b"}, "t"), InputError);      // no root
  EXPECT_THROW(orderTree({{0, 1}}, 3, {"a", "b", "c"}, "t"), InputError);         // c loose
}

TEST(ChainSpec, TreeFileErrorsNameTheLine) {
  TempDir tmp;
  const std::vector<std::string> names = {"pelvis", "thigh", "shank"};
  test::writeText(tmp.file("ok.txt"), "# leg\npelvis thigh\n\nthigh\tshank\n");
  EXPECT_EQ(readTreeFile(tmp.file("ok.txt"), names).joints.size(), 2u);
  test::writeText(tmp.file("bad.txt"), "pelvis thigh\nthigh shank foot\n");
  try {
    readTreeFile(tmp.file("bad.txt"), names);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(e.line(), 2);
  }
  test::writeText(tmp.file("unknown.txt"), "pelvis thigh\nthigh ankle\n");
  try {
    readTreeFile(tmp.file("unknown.txt"), names);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(e.line(), 2);
    EXPECT_NE(std::string(e.what()).find("ankle"), std::string::npos);
  }
}

TEST(ChainCsv, RoundTripsAndNamesBadCells) {
  TempDir tmp;
  sim::SimulationOptions o = test::simOptions("gait", 10.0);
  const sim::LimbSimulation s = sim::simulateLimb(o);
  const std::string path = tmp.file("limb.csv");
  test::writeText(path, formatChainCsv(s.trial));
  ASSERT_TRUE(isChainCsv(path));
  const ChainTrial back = readChainCsv(path);
  ASSERT_EQ(back.names, s.trial.names);
  ASSERT_EQ(back.size(), s.trial.size());
  EXPECT_NEAR(back.rate_hz, 100.0, 1e-6);
  for (std::size_t i = 0; i < back.sensors(); ++i) {
    EXPECT_LT((back.acc[i] - s.trial.acc[i]).cwiseAbs().maxCoeff(), 1e-6);
    EXPECT_LT((back.gyr[i] - s.trial.gyr[i]).cwiseAbs().maxCoeff(), 1e-8);
  }
  // A text cell: file, line and column.
  std::string text = test::readText(path);
  const std::size_t line3 = text.find('\n', text.find('\n') + 1) + 1;
  const std::size_t comma = text.find(',', text.find(',', line3) + 1);
  text.replace(comma + 1, text.find(',', comma + 1) - comma - 1, "oops");
  test::writeText(tmp.file("bad.csv"), text);
  try {
    readChainCsv(tmp.file("bad.csv"));
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(e.line(), 3);
    EXPECT_EQ(e.column(), 3);
    EXPECT_NE(std::string(e.what()).find("acc_pelvis_y"), std::string::npos);
  }
  // A sensor with its gyro columns missing.
  test::writeText(tmp.file("half.csv"),
                  "t,acc_a_x,acc_a_y,acc_a_z,gyr_a_x,gyr_a_y,gyr_a_z,acc_b_x,acc_b_y,acc_b_z\n0,0,0,9.8,0,0,0,0,0,9.8\n");
  EXPECT_THROW(readChainCsv(tmp.file("half.csv")), InputError);
  // A two-sensor trial is not a chain trial.
  test::writeText(tmp.file("pair.csv"), "t,acc1_x,acc1_y,acc1_z,gyr1_x,gyr1_y,gyr1_z,acc2_x,acc2_y,acc2_z,gyr2_x,gyr2_y,gyr2_z\n");
  EXPECT_FALSE(isChainCsv(tmp.file("pair.csv")));
}

// The limb's sensors measure what the model says: at the true orientations,
// r and biases every joint's link (paper eq. 4-5) holds to the noise, and
// the thigh and shank move exactly as in the two-segment motion; for every
// motion with a limb (gait, chair rises with the foot on the floor, the
// ergometer with the hip held).
class LimbSimulator : public ::testing::TestWithParam<const char*> {};

TEST_P(LimbSimulator, LinksHoldAtTheTruthAndTheKneeIsTheTwoSegmentOne) {
  const std::string motion_name = GetParam();
  const sim::LimbSimulation s = sim::simulateLimb(test::simOptions(motion_name, 20.0, "ideal", 4));
  const ChainTrial& tr = s.trial;
  const double dt = tr.dt();
  for (std::size_t j = 0; j < s.spec.joints.size(); ++j) {
    const ChainLink& l = s.spec.joints[j];
    double worst = 0.0;
    for (std::size_t k = 2; k + 2 < tr.size(); ++k) {
      const auto c = static_cast<Eigen::Index>(k);
      auto ajc = [&](std::size_t i, const Vec3& r) {
        const Vec3 w = tr.gyr[i].col(c);
        const Vec3 dw = (tr.gyr[i].col(c + 1) - tr.gyr[i].col(c - 1)) / (2.0 * dt);
        return Vec3(s.q_GS[i][k] * (Vec3(tr.acc[i].col(c)) - s.acc_bias[i] + leverMatrix(w, dw) * r));
      };
      worst = std::max(worst, (ajc(l.parent, s.r_parent[j]) - ajc(l.child, s.r_child[j])).norm());
    }
    // Central differences of the rate: O(dt^2) of the angular jerk.
    EXPECT_LT(worst, 0.05) << motion_name << " joint " << j;
  }
  sim::MotionParams mp;
  mp.duration_s = 20.0;
  mp.seed = 4;
  const auto motion = sim::makeMotion(motion_name, mp);
  for (double t : {3.0, 7.5, 12.25}) {
    const sim::MotionState a = motion->at(t);
    const sim::LimbState b = motion->limbAt(t);
    EXPECT_LT((a.seg1.R - b.seg[1].R).norm(), 1e-12);
    EXPECT_LT((a.seg2.R - b.seg[2].R).norm(), 1e-12);
    EXPECT_LT((a.a_jc_G - b.a_origin_G[2]).norm(), 1e-12);
  }
}

INSTANTIATE_TEST_SUITE_P(Motions, LimbSimulator, ::testing::Values("gait", "chair", "cycling"));

TEST(LimbSimulatorMotions, RobotAndArbitraryHaveNoLimb) {
  EXPECT_THROW(sim::simulateLimb(test::simOptions("robot", 10.0)), InputError);
  EXPECT_THROW(sim::simulateLimb(test::simOptions("arbitrary", 10.0)), InputError);
}

// Two sensors are the chain's special case: the same code path gives the
// same numbers as the two-sensor smoother.
TEST(ChainSmoother, TwoSensorsAreThePairSmoother) {
  const sim::Simulation s = sim::simulate(test::simOptions("gait", 40.0, "good", 2));
  // The calibration held: a chain's own biases are a per-joint part plus a
  // shared correction per sensor, so only the held case is the same problem.
  PipelineOptions po;
  setCalibrationMode(po.smoother, "none");
  const PipelineResult pair = estimateJointAngles(s.trial, checkTrial(s.trial), po);
  const ChainTrial chain = test::twoSensorChain(s.trial);
  ChainOptions co;
  // The pair smoother's settings (a chain's own: r re-estimated, 50 Hz, 300-s windows).
  co.calibrate = "none";
  co.max_rate_hz = 0.0;
  co.window_s = 0.0;
  const ChainResult res = estimateChain(chain, parseChain("thigh,shank", chain.names, "test"), co);
  ASSERT_EQ(res.joints.size(), 1u);
  const std::vector<Quat> rel = pair.relative();
  ASSERT_EQ(res.joints[0].q_rel.size(), rel.size());
  double worst = 0.0;
  for (std::size_t k = 0; k < rel.size(); ++k) {
    worst = std::max(worst, (positiveW(rel[k]).coeffs() - positiveW(res.joints[0].q_rel[k]).coeffs())
                                .cwiseAbs()
                                .maxCoeff());
  }
  EXPECT_LT(worst, 1e-12);
}

// With the chain's default calibration ("pairs": each joint by its own
// two-sensor calibration solve, then the chain with it held) two sensors are
// the pair smoother with r and the biases estimated: the same calibration
// solve, the same full-rate solve after it.
TEST(ChainSmoother, TwoSensorsCalibratedAsAPairAreThePairSmoother) {
  const sim::Simulation s = sim::simulate(test::simOptions("gait", 40.0, "good", 2));
  const PipelineResult pair = estimateJointAngles(s.trial, checkTrial(s.trial), PipelineOptions{});
  ASSERT_EQ(pair.calibration_source, "smoother");
  const ChainTrial chain = test::twoSensorChain(s.trial);
  ChainOptions co;
  ASSERT_EQ(co.calibrate, "pairs");
  co.window_s = 0.0;  // a chain's 240-s windows (none at 40 s either way)
  const ChainResult res = estimateChain(chain, parseChain("thigh,shank", chain.names, "test"), co);
  ASSERT_EQ(res.joints.size(), 1u);
  EXPECT_TRUE(res.pair_calibration);
  const LinkCalibration& c = res.joints[0].calibration;
  EXPECT_LT((c.r1 - pair.calibration.r1).norm(), 1e-12);
  EXPECT_LT((c.r2 - pair.calibration.r2).norm(), 1e-12);
  EXPECT_LT((c.b1 - pair.calibration.b1).norm(), 1e-12);
  EXPECT_LT((c.b2 - pair.calibration.b2).norm(), 1e-12);
  const std::vector<Quat> rel = pair.relative();
  ASSERT_EQ(res.joints[0].q_rel.size(), rel.size());
  double worst = 0.0;
  for (std::size_t k = 0; k < rel.size(); ++k) worst = std::max(worst, test::angleDeg(rel[k], res.joints[0].q_rel[k]));
  // The same iterations and costs (to the log's 7 digits); the angles agree
  // to 3e-6 deg here, not to rounding as with the calibration held above.
  EXPECT_LT(worst, 1e-4);
}

// --no-full-rate with "pairs": no chain solve; the pairs' calibrations and
// orientations composed down the tree are the answer.
TEST(ChainSmoother, PairsWithoutTheChainSolveAreThePairsComposed) {
  const sim::LimbSimulation s = sim::simulateLimb(test::simOptions("gait", 60.0, "good", 2));
  ChainOptions o;
  o.pipeline.smoother.refine_full_rate = false;
  const ChainResult res = estimateChain(s.trial, s.spec, o);
  ASSERT_EQ(res.joints.size(), 3u);
  EXPECT_TRUE(res.pair_calibration);
  const auto from = static_cast<std::size_t>(5.0 * s.trial.rate_hz);
  for (std::size_t j = 0; j < 3; ++j) {
    EXPECT_LT(test::rmsDeg(res.joints[j].q_rel, s, j, from), j == 0 ? 0.6 : 0.3) << res.joints[j].name;
    EXPECT_LT((res.joints[j].calibration.r1 - s.r_parent[j]).norm(), 0.01) << res.joints[j].name;
  }
  // The knee's calibration is its pair's.
  const ImuTrial knee = s.trial.pair(1, 2);
  const PipelineResult alone = estimateJointAngles(knee, checkTrial(knee), PipelineOptions{});
  EXPECT_LT((res.joints[1].calibration.r2 - alone.calibration.r2).norm(), 1e-9);
}

// Four sensors on simulated gait (good grade, r and biases estimated), 90 s:
// knee and ankle within the two-sensor smoother's target of 0.3 deg, the
// hip (the pelvis barely tilts: its bias rests on the pelvis-thigh fit)
// within 0.6 deg; r within 1 cm. (Measured over seeds: docs/validation.md.)
TEST(ChainSmoother, LowerLimbGaitWithinTheTarget) {
  const sim::LimbSimulation s = sim::simulateLimb(test::simOptions("gait", 90.0, "good", 2));
  const ChainResult res = estimateChain(s.trial, s.spec);
  ASSERT_EQ(res.joints.size(), 3u);
  const auto from = static_cast<std::size_t>(5.0 * s.trial.rate_hz);
  for (std::size_t j = 0; j < 3; ++j) {
    const double e = test::rmsDeg(res.joints[j].q_rel, s, j, from);
    EXPECT_LT(e, j == 0 ? 0.6 : 0.3) << res.joints[j].name;
    // r within 1 cm of the truth.
    EXPECT_LT((res.joints[j].calibration.r1 - s.r_parent[j]).norm(), 0.01) << res.joints[j].name;
    EXPECT_LT((res.joints[j].calibration.r2 - s.r_child[j]).norm(), 0.01) << res.joints[j].name;
  }
  EXPECT_TRUE(res.smoother.converged);
}

// The calibration solve of four sensors runs on Eigen's sparse Cholesky by
// default (`--sparse auto`, for speed: docs/performance.md), the rest on
// SuiteSparse's; either factorisation of the same normal equations gives the
// same solution.
TEST(ChainSmoother, SparseLibrariesGiveTheSameSolution) {
  const sim::LimbSimulation s = sim::simulateLimb(test::simOptions("gait", 60.0, "good", 3));
  ChainOptions o;
  o.calibrate = "rb";  // the chain's own calibration solve
  o.pipeline.smoother.sparse_library = "eigen";
  const ChainResult by_eigen = estimateChain(s.trial, s.spec, o);
  o.pipeline.smoother.sparse_library = "suitesparse";
  const ChainResult by_suitesparse = estimateChain(s.trial, s.spec, o);
  ASSERT_EQ(by_eigen.joints.size(), 3u);
  ASSERT_EQ(by_suitesparse.joints.size(), 3u);
  for (std::size_t j = 0; j < 3; ++j) {
    const auto& a = by_eigen.joints[j];
    const auto& b = by_suitesparse.joints[j];
    ASSERT_EQ(a.q_rel.size(), b.q_rel.size());
    double worst = 0.0;
    for (std::size_t k = 0; k < a.q_rel.size(); ++k) worst = std::max(worst, test::angleDeg(a.q_rel[k], b.q_rel[k]));
    EXPECT_LT(worst, 1e-4) << a.name;
    EXPECT_LT((a.calibration.r1 - b.calibration.r1).norm(), 1e-7) << a.name;
    EXPECT_LT((a.calibration.r2 - b.calibration.r2).norm(), 1e-7) << a.name;
  }
}

// The ergometer's limb without the pelvis (the hip's centre stays put on the
// saddle, so the link shows no relative heading of pelvis and thigh; chain.md,
// "Limits"): knee and ankle as one chain within the two-sensor target.
/// An ergometer limb (--vary) without the pelvis, smoothed as one chain.
struct ErgometerLeg {
  sim::LimbSimulation s;
  ChainResult res;
};
ErgometerLeg ergometerLeg(double duration_s, const std::string& grade, unsigned seed,
                          const std::string& calibrate = "pairs") {
  sim::SimulationOptions o = test::simOptions("cycling", duration_s, grade, seed);
  o.vary = true;
  ErgometerLeg e{sim::simulateLimb(o), {}};
  const ChainTrial leg = selectSensors(e.s.trial, {"thigh_l", "shank_l", "foot_l"}, "test");
  ChainOptions co;
  co.calibrate = calibrate;
  e.res = estimateChain(leg, parseChain("thigh_l,shank_l,foot_l", leg.names, "test"), co);
  return e;
}

TEST(ChainSmoother, ErgometerKneeAndAnkle) {
  const auto [s, res] = ergometerLeg(180.0, "good", 3);
  ASSERT_EQ(res.joints.size(), 2u);
  const auto from = static_cast<std::size_t>(5.0 * s.trial.rate_hz);
  for (std::size_t j = 0; j < 2; ++j) {
    // Measured: knee 0.09, ankle 0.09 deg.
    EXPECT_LT(test::rmsDeg(res.joints[j].q_rel, s, j + 1, from), 0.3) << res.joints[j].name;
  }
}

// A middle sensor's two links each correct their own bias of it: with one
// correction per sensor shared by both, the shank's knee and ankle links
// pulled it apart and, through directions the planar pedalling leaves weak,
// the thigh's correction went to -1.3 m/s^2 (this trial: knee 4.2 deg; 180 s:
// 10.4). Measured now: 0.17 deg.
TEST(ChainSmoother, ConsumerErgometerKneeKeepsItsOwnBiases) {
  const auto [s, res] = ergometerLeg(60.0, "consumer", 2, "rb");
  ASSERT_EQ(res.joints.size(), 2u);
  EXPECT_LT(test::rmsDeg(res.joints[0].q_rel, s, 1, static_cast<std::size_t>(5.0 * s.trial.rate_hz)), 1.0);
  // Every joint has its own correction blocks: 2 per joint.
  EXPECT_EQ(res.smoother.calibration.biasBlocks(), 4u);
}

// One sensor pair whose start filter had trusted the link too much
// (consumer grade, rates differentiated unfiltered, r 0.3 m: it locked
// 120 deg away and the smoother did not converge) now starts right.
TEST(ChainSmoother, ConsumerGradeFootPairStartsRight) {
  sim::SimulationOptions o = test::simOptions("gait", 180.0, "consumer", 17);
  o.vary = true;
  const sim::LimbSimulation s = sim::simulateLimb(o);
  const ImuTrial ankle = s.trial.pair(2, 3);
  const PipelineResult res = estimateJointAngles(ankle, checkTrial(ankle), PipelineOptions{});
  ASSERT_TRUE(res.smoother);
  EXPECT_TRUE(res.smoother->converged);
  // Measured: 0.14 deg (before: no convergence from a start 5e11 in cost).
  EXPECT_LT(test::rmsDeg(res.relative(), s, 2, static_cast<std::size_t>(5.0 * ankle.rate_hz)), 0.4);
}

// Both legs (simulate --limb --legs both): the left leg's four sensors as
// --limb alone writes them, the right leg's three after them, the tree file
// that --tree reads; every joint of the tree smoothed to its truth.
TEST(ChainCli, BothLegsSimulatedAndSmoothedAsATree) {
  TempDir tmp;
  const std::string one = tmp.file("leg"), both = tmp.file("legs");
  ASSERT_EQ(test::runJointkin("-q simulate gait --limb --duration 60 -o '" + one + "'").exit_code, 0);
  auto r = test::runJointkin("-q simulate gait --limb --legs both --duration 60 -o '" + both + "'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const ChainTrial a = readChainCsv(one + ".csv"), b = readChainCsv(both + ".csv");
  ASSERT_EQ(b.sensors(), 7u);
  EXPECT_EQ(b.names[4], "thigh_r");
  for (std::size_t i = 0; i < a.sensors(); ++i) {
    EXPECT_EQ(a.names[i], b.names[i]);
    EXPECT_TRUE(a.acc[i].isApprox(b.acc[i], 0.0) && a.gyr[i].isApprox(b.gyr[i], 0.0)) << a.names[i];
  }
  EXPECT_EQ(test::readText(both + "_tree.txt").find("pelvis thigh_r\nthigh_r shank_r\nshank_r foot_r\n") !=
                std::string::npos,
            true);
  r = test::runJointkin("-q smooth '" + both + ".csv' --tree '" + both + "_tree.txt' --ref '" + both +
                        "_ref.csv' --report '" + both + "_rep.json'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Json joints = json::parseFile(both + "_rep.json").at("joints");
  int n = 0;
  for (const auto& [name, j] : joints.items()) {
    EXPECT_LT(j.at("evaluation").at("error_angle_deg").at("rms").get<double>(), 0.3) << name;
    ++n;
  }
  EXPECT_EQ(n, 6);
  // Both legs are a limb's, of gait or jogging.
  r = test::runJointkin("-q simulate gait --legs both -o '" + tmp.file("x") + "'");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--legs both is for a limb"), std::string::npos) << r.err;
  r = test::runJointkin("-q simulate chair --limb --legs both -o '" + tmp.file("x") + "'");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("both legs: gait and jog so far"), std::string::npos) << r.err;
  EXPECT_FALSE(test::fs::exists(tmp.file("x.csv")));
}

TEST(ChainCli, SmoothWritesEveryJointAndRefusesPairOptions) {
  TempDir tmp;
  const std::string p = tmp.file("limb");
  ASSERT_EQ(test::runJointkin("-q simulate gait --limb --duration 40 -o '" + p + "'").exit_code, 0);
  const auto r = test::runJointkin("-q smooth '" + p + ".csv' --report '" + p + "_rep.json'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  for (const char* j : {"pelvis-thigh_l", "thigh_l-shank_l", "shank_l-foot_l"}) {
    EXPECT_TRUE(test::fs::exists(p + "_smooth_" + std::string(j) + ".csv")) << j;
  }
  EXPECT_TRUE(test::fs::exists(p + "_smooth_orientations.csv"));
  const std::string rep = test::readText(p + "_rep.json");
  EXPECT_NE(rep.find("\"joints\""), std::string::npos);
  // Every sensor's gyro bias with its 1-sigma from the still start (good
  // grade, 5 s still: a few 1e-5 rad/s).
  const Json cal = json::parseFile(p + "_rep.json").at("sensor_calibration");
  for (const char* s : {"pelvis", "thigh_l", "shank_l", "foot_l"}) {
    const double sigma = cal.at(s).at("gyr_bias_sigma_rad_s").get<double>();
    EXPECT_GT(sigma, 0.0) << s;
    EXPECT_LT(sigma, 2e-4) << s;
  }
  // Options of the two-sensor problem are refused before any work.
  for (const char* flag : {"--knee-calibration k.json", "--r1 0 0 0.1 --r2 0 0 -0.1", "--acc-lag 10"}) {
    const auto bad = test::runJointkin("-q smooth '" + p + ".csv' --anatomical " + flag + " -o '" +
                                       tmp.file("x") + "'");
    EXPECT_EQ(bad.exit_code, 2) << flag;
    EXPECT_NE(bad.err.find(std::string(flag).substr(0, 4)), std::string::npos) << bad.err;
    EXPECT_FALSE(test::fs::exists(tmp.file("x_pelvis-thigh_l.csv")));
  }
  const auto unknown = test::runJointkin("-q smooth '" + p + ".csv' --chain pelvis,thigh_l,knee,foot_l");
  EXPECT_EQ(unknown.exit_code, 2);
  EXPECT_NE(unknown.err.find("knee"), std::string::npos);
}

// The chain's knee gets the two-sensor anatomical angles (issue 15, outputs
// "with the anatomical issue"): the same functional calibration on the
// chain's estimate of the joint, within the anatomical issue's targets
// against the simulator's truth and within 0.1 deg of the knee solved alone.
TEST(ChainAnatomy, KneeAnglesMatchTheTruthAndTheKneeAlone) {
  const sim::LimbSimulation s = sim::simulateLimb(test::simOptions("gait", 60.0, "good", 3));
  KneeCalibrationOptions k;
  k.side = Side::Left;
  const std::vector<ChainKnee> knee = {{"thigh_l-shank_l", k}};
  const ChainAngles chain = smoothChain(s.trial, s.spec, {}, {}, knee);
  const ChainTrial pair = selectSensors(s.trial, {"thigh_l", "shank_l"}, "test");
  const ChainAngles alone = smoothChain(pair, parseChain("thigh_l,shank_l", pair.names, "test"), {}, {}, knee);
  ASSERT_TRUE(chain.joints[1].anatomical && alone.joints[0].anatomical);
  EXPECT_FALSE(chain.joints[0].anatomical || chain.joints[2].anatomical);
  const auto from = static_cast<std::size_t>(5.0 * s.trial.rate_hz);
  const double target[3] = {1.0, 1.5, 2.0};  // flexion, adduction, rotation [deg]
  for (int a = 0; a < 3; ++a) {
    double e2 = 0.0, d2 = 0.0;
    for (std::size_t i = from; i < s.trial.size(); ++i) {
      const double c = chain.joints[1].anatomical->angles_deg[i][a];
      e2 += std::pow(c - s.knee_deg[i][a], 2);
      d2 += std::pow(c - alone.joints[0].anatomical->angles_deg[i][a], 2);
    }
    const double n = static_cast<double>(s.trial.size() - from);
    EXPECT_LT(std::sqrt(e2 / n), target[a]) << kAnatomicalAxes[a];
    EXPECT_LT(std::sqrt(d2 / n), 0.1) << kAnatomicalAxes[a];
  }
  const Json& rep = chain.report.at("joints").at(1).at("anatomical");
  EXPECT_EQ(rep.at("side"), "left");
  EXPECT_TRUE(chain.report.at("joints").at(0).find("anatomical") == chain.report.at("joints").at(0).end());
  // A knee that is not a joint of the chain, or named twice, is refused
  // before any work, naming the chain's joints.
  try {
    smoothChain(s.trial, s.spec, {}, {}, {{"thigh_l-foot_l", k}});
    ADD_FAILURE() << "not refused";
  } catch (const InputError& e) {
    EXPECT_EQ(e.setting(), Setting::Knees);
    EXPECT_NE(std::string(e.what()).find("pelvis-thigh_l, thigh_l-shank_l, shank_l-foot_l"), std::string::npos) << e.what();
  }
  EXPECT_THROW(smoothChain(s.trial, s.spec, {}, {}, {knee[0], knee[0]}), InputError);
}

// smooth CHAIN --anatomical --format opensim: the knee's file gets the
// anatomical columns (the side from the names), the .mot holds them as
// knee_angle_l..., the .sto every sensor as OpenSense's IMU (thigh_l ->
// femur_l_imu), levelled by the report's q_LG, to 1e-9 of the orientations CSV.
TEST(ChainCli, AnatomicalKneeAndOpenSimFiles) {
  TempDir tmp;
  const std::string p = tmp.file("limb");
  ASSERT_EQ(test::runJointkin("-q simulate gait --limb --duration 40 -o '" + p + "'").exit_code, 0);
  const auto r = test::runJointkin("-q smooth '" + p + ".csv' --anatomical --gait --format opensim -o '" +
                                   tmp.file("out") + "' --report '" + tmp.file("rep.json") + "'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  // --gait: the knee's gait cycles in its joint of the report (40 s of gait).
  const Json joints = json::parseFile(tmp.file("rep.json")).at("joints");
  EXPECT_GT(joints.at(1).at("gait").at("cycles").get<int>(), 10);
  EXPECT_TRUE(joints.at(0).find("gait") == joints.at(0).end());
  const AnglesTable knee = readAnglesCsv(tmp.file("out_thigh_l-shank_l.csv"));
  ASSERT_EQ(knee.anatomical_deg.size(), knee.t.size());
  EXPECT_TRUE(readAnglesCsv(tmp.file("out_pelvis-thigh_l.csv")).anatomical_deg.empty());
  const OpenSimTable mot = readOpenSimTable(tmp.file("out.mot"));
  ASSERT_EQ(mot.labels, (std::vector<std::string>{"time", "knee_angle_l", "knee_adduction_l", "knee_rotation_l"}));
  const std::vector<double> flex = mot.numbers("knee_angle_l");
  ASSERT_EQ(flex.size(), knee.t.size());
  for (std::size_t k = 0; k < flex.size(); k += 97) EXPECT_NEAR(flex[k], knee.anatomical_deg[k][0], 1e-6);
  const OpenSimTable sto = readOpenSimTable(tmp.file("out_orientations.sto"));
  ASSERT_EQ(sto.labels, (std::vector<std::string>{"time", "pelvis_imu", "femur_l_imu", "tibia_l_imu", "calcn_l_imu"}));
  const Json rep = json::parseFile(tmp.file("rep.json"));
  // Levelled (q_LG), then turned about the vertical to face +X at the knee's pose.
  const Quat q_LG = Quat(Eigen::AngleAxisd(rep.at("opensim").at("heading_turn_deg").get<double>() / kDegPerRad,
                                           Vec3::UnitZ())) *
                    json::toQuat(rep.at("opensim").at("q_LG"));
  const std::string orient = test::readText(tmp.file("out_orientations.csv"));
  const std::vector<std::string> rows = splitFields(orient, '\n');
  for (std::size_t k = 0; k < flex.size(); k += 211) {
    const std::vector<std::string> c = splitFields(rows[k + 1], ',');
    for (std::size_t i = 0; i < 4; ++i) {
      const Quat q(std::stod(c[1 + 4 * i]), std::stod(c[2 + 4 * i]), std::stod(c[3 + 4 * i]), std::stod(c[4 + 4 * i]));
      const Quat d = sto.quaternions(sto.labels[i + 1])[k].conjugate() * (q_LG * q.normalized());
      EXPECT_LT(2.0 * std::asin(std::min(1.0, d.vec().norm())), 1e-8) << i << " " << k;  // [rad]
    }
  }
  // --knee without --anatomical, a --knee that is no joint, no side: exit 2, nothing written.
  for (const char* bad : {"--knee thigh_l-shank_l", "--anatomical --knee thigh_l-foot_l",
                          "--anatomical --knee pelvis-thigh_l --calib-pose 1:x"}) {
    const auto b = test::runJointkin("-q smooth '" + p + ".csv' " + bad + " -o '" + tmp.file("bad") + "'");
    EXPECT_EQ(b.exit_code, 2) << bad << ": " << b.err;
    EXPECT_FALSE(test::fs::exists(tmp.file("bad_thigh_l-shank_l.csv"))) << bad;
  }
}

// A joint that cannot be started (a sensor that never moves) is exit 1
// naming the joint, without a two-sensor option to try, and nothing written.
TEST(ChainCli, AJointWithoutExcitationNamesTheJoint) {
  TempDir tmp;
  sim::LimbSimulation s = sim::simulateLimb(test::simOptions("gait", 30.0));
  for (auto* m : {&s.trial.acc[3], &s.trial.gyr[3]}) {
    for (Eigen::Index k = 1; k < m->cols(); ++k) m->col(k) = m->col(0);
  }
  test::writeText(tmp.file("frozen.csv"), formatChainCsv(s.trial));
  const auto r = test::runJointkin("-q smooth '" + tmp.file("frozen.csv") + "' -o '" + tmp.file("out") + "'");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("joint shank_l-foot_l"), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("--r1"), std::string::npos) << r.err;
  EXPECT_FALSE(test::fs::exists(tmp.file("out_pelvis-thigh_l.csv")));
  EXPECT_FALSE(test::fs::exists(tmp.file("out_orientations.csv")));
}

// A chain whose gyros are read in deg/s: the two-sensor refusal, per joint
// and before the pairs' solves (the smoother ran them to 100 iterations and
// asked for more; the offline filter fell back to the joint-centre fits and
// left with exit 0, its links' median NIS 4-79 after their re-locks).
TEST(ChainCli, AGyroInTheWrongUnitIsRefusedPerJoint) {
  TempDir tmp;
  const std::string p = tmp.file("limb");
  ASSERT_EQ(test::runJointkin("-q simulate gait --limb --duration 60 --seed 2 -o '" + p + "'").exit_code, 0);
  for (const char* method : {"smooth", "filter"}) {
    const auto r = test::runJointkin(std::string("-q ") + method + " '" + p + ".csv' --gyr-unit deg/s -o '" +
                                     tmp.file("out") + "'");
    EXPECT_EQ(r.exit_code, 1) << method;
    EXPECT_NE(r.err.find("joint pelvis-thigh_l: the smoother's start filter"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("(--gyr-unit)"), std::string::npos) << r.err;
    EXPECT_FALSE(test::fs::exists(tmp.file("out_orientations.csv"))) << method;
  }
}

// The same streamed: a gait's chain filter re-locks every 2 s and kept its
// worst joint's median NIS at 49-87 (exit 0 under the bound of 100 before);
// a chair rise's and a cycling limb's hips find no moving sample, and the
// message now says why that is likely.
TEST(ChainCli, AStreamedGyroInTheWrongUnitIsRefused) {
  TempDir tmp;
  for (const char* motion : {"gait", "chair", "cycling"}) {
    const std::string p = tmp.file(motion);
    ASSERT_EQ(test::runJointkin(std::string("-q simulate ") + motion + " --limb --duration 60 --seed 1 -o '" + p + "'").exit_code, 0);
    const auto r = test::runJointkin("-q filter --online --gyr-unit deg/s", p + ".csv");
    EXPECT_EQ(r.exit_code, 1) << motion;
    EXPECT_NE(r.err.find("(--gyr-unit)"), std::string::npos) << motion << ": " << r.err;
    if (std::string(motion) != "gait") {
      EXPECT_NE(r.err.find("within a second while its rates add up to"), std::string::npos) << r.err;
    }
    // The same stream in its unit runs (not the chair rise's: its ankle
    // barely moves in the 20 s it calibrates on).
    if (std::string(motion) != "chair") {
      EXPECT_EQ(test::runJointkin("-q filter --online", p + ".csv").exit_code, 0) << motion;
    }
  }
}

// The check for a chain header must not read a piped trial's header away
// (the chain work broke `smooth /dev/stdin` until this was seen).
TEST(ChainCli, APipedTwoSensorTrialStillSmooths) {
  TempDir tmp;
  const auto r = test::runJointkin("-q smooth /dev/stdin -o '" + tmp.file("out.csv") + "'",
                                   test::sourcePath("sample_data/sim_gait.csv"));
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(test::fs::exists(tmp.file("out.csv")));
}

// A chain trial in a study folder runs as a chain: one angles file per
// joint, one summary row per joint; a re-run leaves it alone, a forced one
// that fails leaves none of its earlier files.
// --plot on a chain trial: one PNG per joint (it was silently ignored before).
TEST(ChainCli, PlotsEveryJoint) {
  TempDir tmp;
  const std::string p = tmp.file("limb");
  ASSERT_EQ(test::runJointkin("-q simulate gait --limb --duration 20 -o '" + p + "'").exit_code, 0);
  const auto r = test::runJointkin("-q smooth '" + p + ".csv' --anatomical -o '" + tmp.file("o") +
                                   "' --plot '" + tmp.file("plots") + "' --report '" + tmp.file("r.json") + "'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  for (const char* j : {"pelvis-thigh_l", "thigh_l-shank_l", "shank_l-foot_l"}) {
    EXPECT_GT(test::fs::file_size(tmp.path() / "plots" / ("o_" + std::string(j) + ".png")), 10000u) << j;
  }
  EXPECT_EQ(json::parseFile(tmp.file("r.json")).at("plots").size(), 3u);
  EXPECT_EQ(test::runJointkin("-q smooth '" + p + ".csv' --markdown '" + tmp.file("m.md") + "'").exit_code, 2);
}

// batch --anatomical: a chain trial's knee gets its angles and gait cycles.
TEST(ChainCli, BatchGivesAChainsKneeItsAnatomicalAngles) {
  TempDir tmp;
  const auto study = tmp.path() / "study";
  test::fs::create_directories(study / "s1");
  const sim::LimbSimulation s = sim::simulateLimb(test::simOptions("gait", 30.0));
  test::writeText((study / "s1" / "walk.csv").string(), formatChainCsv(s.trial));
  const std::string out = tmp.file("out");
  const auto r = test::runJointkin("batch '" + study.string() + "' -o '" + out + "' --anatomical --side left");
  ASSERT_EQ(r.exit_code, 0) << r.err << test::readText(out + "/summary.csv");
  EXPECT_EQ(readAnglesCsv(out + "/s1/walk_smooth_thigh_l-shank_l.csv").anatomical_deg.size(), s.trial.size());
  // The knee's row has its gait cycles (after the status), the others' rows none.
  int knee_rows = 0;
  for (const std::string& line : splitFields(test::readText(out + "/summary.csv"), '\n')) {
    if (line.find(",thigh_l-shank_l") != std::string::npos) {
      ++knee_rows;
      EXPECT_EQ(line.find(",ok,,"), std::string::npos) << line;
    } else if (line.find(",pelvis-thigh_l") != std::string::npos) {
      EXPECT_NE(line.find(",ok,,,,pelvis-thigh_l"), std::string::npos) << line;
    }
  }
  EXPECT_EQ(knee_rows, 1);
}

// --ref on a chain (one reference body per sensor, as simulate --limb
// writes PREFIX_ref.csv): every joint scored as two sensors are (its
// constant misalignments fitted, eq. 11), in its joint of the report; a
// body missing leaves its joints unscored, none left is exit 2 before the
// solve; the gyros find glitches per joint; evaluate --joint scores one
// joint's file the same way.
TEST(ChainCli, RefScoresEveryJoint) {
  TempDir tmp;
  const std::string p = tmp.file("limb");
  const sim::SimulationOptions so = test::simOptions("gait", 40.0);
  ASSERT_EQ(test::runJointkin("-q simulate gait --limb --duration 40 -o '" + p + "'").exit_code, 0);
  const sim::LimbSimulation s = sim::simulateLimb(so);  // the same trial
  // The shank's body turned by 40 deg for 3 samples (a marker swap).
  std::vector<std::string> rows = splitFields(test::readText(p + "_ref.csv"), '\n');
  const std::vector<std::string> head = splitFields(rows[0], ',');
  const std::size_t shank = static_cast<std::size_t>(std::find(head.begin(), head.end(), "shank_l_q_w") - head.begin());
  ASSERT_LT(shank, head.size());
  for (std::size_t k = 2001; k <= 2003; ++k) {
    std::vector<std::string> c = splitFields(rows[k], ',');
    const Quat q(std::stod(c[shank]), std::stod(c[shank + 1]), std::stod(c[shank + 2]), std::stod(c[shank + 3]));
    const Quat g = q * Quat(Eigen::AngleAxisd(40.0 * kRadPerDeg, Vec3::UnitX()));
    c[shank] = std::to_string(g.w()), c[shank + 1] = std::to_string(g.x());
    c[shank + 2] = std::to_string(g.y()), c[shank + 3] = std::to_string(g.z());
    std::string line;
    for (const auto& f : c) line += (line.empty() ? "" : ",") + f;
    rows[k] = line;
  }
  std::string ref;
  for (const auto& r : rows) ref += r + "\n";
  test::writeText(tmp.file("ref.csv"), ref);
  const auto r = test::runJointkin("-q smooth '" + p + ".csv' --ref '" + tmp.file("ref.csv") + "' -o '" +
                                   tmp.file("out") + "' --report '" + tmp.file("rep.json") + "' --markdown '" +
                                   tmp.file("m.md") + "'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Json joints = json::parseFile(tmp.file("rep.json")).at("joints");
  ASSERT_EQ(joints.size(), 3u);
  const char* names[3] = {"pelvis-thigh_l", "thigh_l-shank_l", "shank_l-foot_l"};
  for (std::size_t j = 0; j < 3; ++j) {
    const Json& e = joints.at(j).at("evaluation");
    const double rms = e.at("error_angle_deg").at("rms").get<double>();
    // Against the truth (no alignment): the scores can only be lower, by the
    // constant part of the error the misalignment fit takes up.
    const AnglesTable est = readAnglesCsv(tmp.file("out_" + std::string(names[j]) + ".csv"));
    const double truth = test::rmsDeg(est.q_S1S2, s, j, 0);
    EXPECT_GT(rms, 0.005) << names[j];
    EXPECT_LT(rms, truth + 0.02) << names[j] << " truth " << truth;
    EXPECT_LT(rms, 0.3) << names[j];
    EXPECT_NEAR(e.at("misalignment_deg").at(0).get<double>(), so.misalignment_deg, 0.5) << names[j];
    // The glitch: on the joints of the shank only.
    EXPECT_EQ(e.at("reference_glitches").at("samples").get<int>(), j == 0 ? 0 : 3) << names[j];
  }
  EXPECT_EQ(splitFields(test::readText(tmp.file("m.md")), '#').size(), 4u);  // three sections
  // evaluate on one joint's file: the joint from the file's name, the same score.
  const auto ev = test::runJointkin("-q evaluate '" + tmp.file("out_thigh_l-shank_l.csv") + "' --ref '" +
                                    tmp.file("ref.csv") + "' --trial '" + p + ".csv'");
  ASSERT_EQ(ev.exit_code, 0) << ev.err;
  const Json one = json::parse(ev.out);
  EXPECT_EQ(one.at("joint"), "thigh_l-shank_l");
  EXPECT_NEAR(one.at("error_angle_deg").at("rms").get<double>(),
              joints.at(1).at("evaluation").at("error_angle_deg").at("rms").get<double>(), 1e-6);
  EXPECT_EQ(one.at("reference_glitches").at("samples").get<int>(), 3);
  // No foot body: the ankle is not scored (a warning), the others are.
  std::string no_foot;
  for (const auto& row : splitFields(test::readText(p + "_ref.csv"), '\n')) {
    if (row.empty()) continue;
    const std::vector<std::string> c = splitFields(row, ',');
    std::string line;
    for (std::size_t i = 0; i + 4 < c.size(); ++i) line += (i ? "," : "") + c[i];
    no_foot += line + "\n";
  }
  test::writeText(tmp.file("no_foot.csv"), no_foot);
  const auto nf = test::runJointkin("smooth '" + p + ".csv' --ref '" + tmp.file("no_foot.csv") + "' -o '" +
                                    tmp.file("nf") + "' --report '" + tmp.file("nf.json") + "'");
  ASSERT_EQ(nf.exit_code, 0) << nf.err;
  EXPECT_NE(nf.err.find("joint shank_l-foot_l is not scored"), std::string::npos) << nf.err;
  const Json nfj = json::parseFile(tmp.file("nf.json")).at("joints");
  EXPECT_TRUE(nfj.at(1).contains("evaluation"));
  EXPECT_FALSE(nfj.at(2).contains("evaluation"));
  // References that can score no joint: exit 2 before any work, nothing written.
  std::string foot_only;
  for (const auto& row : splitFields(test::readText(p + "_ref.csv"), '\n')) {
    if (row.empty()) continue;
    const std::vector<std::string> c = splitFields(row, ',');
    foot_only += c[0] + "," + c[13] + "," + c[14] + "," + c[15] + "," + c[16] + "\n";
  }
  test::writeText(tmp.file("foot_only.csv"), foot_only);
  test::writeText(tmp.file("two.csv"), "t,q1_w,q1_x,q1_y,q1_z,q2_w,q2_x,q2_y,q2_z\n0,1,0,0,0,1,0,0,0\n");
  for (const auto& [bad, says] : std::vector<std::pair<std::string, std::string>>{
           {"foot_only.csv", "no joint can be scored"}, {"two.csv", "no reference body"}}) {
    const auto b = test::runJointkin("-q smooth '" + p + ".csv' --ref '" + tmp.file(bad) + "' -o '" + tmp.file("bad") + "'");
    EXPECT_EQ(b.exit_code, 2) << bad;
    EXPECT_NE(b.err.find(says), std::string::npos) << b.err;
    EXPECT_FALSE(test::fs::exists(tmp.file("bad_thigh_l-shank_l.csv"))) << bad;
  }
}

TEST(ChainCli, BatchRunsChainTrialsWithARowPerJoint) {
  TempDir tmp;
  const auto study = tmp.path() / "study";
  test::fs::create_directories(study / "s1");
  test::fs::create_directories(study / "s2");
  const sim::LimbSimulation s = sim::simulateLimb(test::simOptions("gait", 12.0));
  test::writeText((study / "s1" / "walk.csv").string(), formatChainCsv(s.trial));
  sim::writeSimulation(sim::simulate(test::simOptions("gait", 12.0)), (study / "s2" / "knee").string());
  // The chain's reference beside it: its joints' rows get their scores.
  sim::writeLimbSimulation(s, tmp.file("limb"));
  test::fs::copy_file(tmp.file("limb_ref.csv"), study / "s1" / "walk_ref.csv");
  const std::vector<StudyTrial> trials = findStudyTrials(study);
  ASSERT_EQ(trials.size(), 2u);
  EXPECT_TRUE(trials[0].problem.empty()) << trials[0].problem;
  EXPECT_EQ(trials[0].chain.size(), 4u);
  EXPECT_TRUE(trials[1].chain.empty());
  const std::string out = tmp.file("out");
  auto r = test::runJointkin("batch '" + study.string() + "' -o '" + out + "' --jobs 2");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string csv = test::readText(out + "/summary.csv");
  for (const char* joint : {"pelvis-thigh_l", "thigh_l-shank_l", "shank_l-foot_l"}) {
    EXPECT_NE(csv.find("s1,walk,1200,12,smooth,"), std::string::npos) << csv;
    EXPECT_NE(csv.find("," + std::string(joint) + "\n"), std::string::npos) << csv;
    EXPECT_TRUE(test::fs::exists(out + "/s1/walk_smooth_" + joint + ".csv")) << joint;
  }
  EXPECT_NE(csv.find("s2,knee,1200,12,smooth,"), std::string::npos) << csv;
  for (const std::string& line : splitFields(csv, '\n')) {
    if (line.rfind("s1,walk,", 0) != 0) continue;
    const std::vector<std::string> c = splitFields(line, ',');
    ASSERT_GE(c.size(), 11u) << line;
    EXPECT_FALSE(c[9].empty()) << line;  // error_rms_deg
    EXPECT_LT(std::stod(c[9]), 0.5) << line;
  }
  EXPECT_TRUE(test::fs::exists(out + "/s1/walk_smooth_orientations.csv"));
  const std::string md = test::readText(out + "/summary.md");
  EXPECT_NE(md.find("2 trials: 2 ok, 0 failed"), std::string::npos) << md;
  EXPECT_NE(md.find("3 joint rows"), std::string::npos) << md;
  EXPECT_NE(md.find("| (all), joint thigh_l-shank_l | 1 |"), std::string::npos) << md;
  // Up to date: left alone.
  const auto before = test::fs::last_write_time(out + "/s1/walk_smooth_thigh_l-shank_l.csv");
  r = test::runJointkin("batch '" + study.string() + "' -o '" + out + "'");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(test::fs::last_write_time(out + "/s1/walk_smooth_thigh_l-shank_l.csv"), before);
  // The chain trial broken, forced: a failed row and none of the old files.
  test::writeText((study / "s1" / "walk.csv").string(),
                  formatChainCsv(s.trial).substr(0, 2000) + "\n1,2\n");
  r = test::runJointkin("batch '" + study.string() + "' -o '" + out + "' --force");
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_FALSE(test::fs::exists(out + "/s1/walk_smooth_thigh_l-shank_l.csv"));
  EXPECT_FALSE(test::fs::exists(out + "/s1/walk_smooth_orientations.csv"));
  EXPECT_NE(test::readText(out + "/summary.csv").find("s1,walk,0,0,smooth,0,,,,,,failed: "),
            std::string::npos);
}

}  // namespace
}  // namespace jointkin

namespace jointkin {
namespace {

// A chain gets the two-sensor trial's refusals and repairs joint by joint: a
// shank gyro clipped at +-2 rad/s (31 % of a gait's samples) refuses the
// chain naming the joint and the sensor (it ran 100 iterations and said the
// smoother did not converge); a 400 m/s^2 one-sample spike in the thigh's
// accelerometer is replaced by its neighbours' mean before anything is fitted.
TEST(ChainSmoother, SaturatedSensorIsRefusedAndASpikeRepaired) {
  const sim::LimbSimulation s = sim::simulateLimb(test::simOptions("gait", 60.0, "good", 1));
  ChainTrial clipped = s.trial;
  clipped.gyr[2] = clipped.gyr[2].cwiseMax(-2.0).cwiseMin(2.0);
  try {
    estimateChain(clipped, s.spec);
    ADD_FAILURE() << "a saturated shank gyro was not refused";
  } catch (const EstimationError& e) {
    EXPECT_NE(std::string(e.what()).find("joint thigh_l-shank_l: shank_l's gyro saturates"),
              std::string::npos) << e.what();
  }
  ChainTrial spiked = s.trial;
  spiked.acc[1](0, 2000) += 400.0;
  const ChainResult a = estimateChain(spiked, s.spec);
  const ChainResult b = estimateChain(s.trial, s.spec);
  for (std::size_t j = 0; j < 3; ++j) {
    double worst = 0.0;
    for (std::size_t k = 0; k < a.joints[j].q_rel.size(); ++k) {
      worst = std::max(worst, test::angleDeg(a.joints[j].q_rel[k], b.joints[j].q_rel[k]));
    }
    EXPECT_LT(worst, 0.01) << a.joints[j].name;
  }
}

}  // namespace
}  // namespace jointkin
