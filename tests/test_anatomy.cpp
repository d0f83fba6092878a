// Anatomical knee angles (anatomy/knee.hpp), gait cycles (anatomy/gait_cycles.hpp)
// and the OpenSim files (io/opensim.hpp), against the simulator's truth and
// independent definitions.
#include <algorithm>
#include <cmath>
#include <iostream>
#include <random>

#include "jointkin/anatomy/gait_cycles.hpp"
#include "jointkin/anatomy/knee.hpp"
#include "jointkin/error.hpp"
#include "jointkin/evaluation/evaluate.hpp"
#include "jointkin/io/angles_csv.hpp"
#include "jointkin/io/json_file.hpp"
#include "jointkin/io/opensim.hpp"
#include "jointkin/io/text_file.hpp"
#include "jointkin/math/euler.hpp"
#include "jointkin/simulate/simulator.hpp"
#include "test_util.hpp"

namespace jointkin {
namespace {

using test::runJointkin;
using test::TempDir;

std::string quoted(const std::string& s) { return "'" + s + "'"; }

Mat3 rot(int axis, double a) { return Eigen::AngleAxisd(a, Vec3::Unit(axis)).toRotationMatrix(); }

/// Rotation angle between two unit quaternions, accurate near 0 (asin of
/// the vector part, not acos of the scalar product).
double smallAngle(const Quat& a, const Quat& b) {
  return 2.0 * std::asin(std::min(1.0, (a.conjugate() * b).vec().norm()));
}

/// Grood & Suntay's definitions from the axes themselves (not a Cardan
/// decomposition): e1 = femur y, e3 = tibia z, e2 = e1 x e3 (floating);
/// flexion: about e1 from the femur's x to e2; adduction: from the angle
/// between e1 and e3; rotation: about e3 from e2 to the tibia's x. Frames x
/// anterior, y left, z up; right-knee signs.
Vec3 groodSuntay(const Mat3& R_FT) {
  const Vec3 xF = Vec3::UnitX(), e1 = Vec3::UnitY();
  const Vec3 xT = R_FT.col(0), e3 = R_FT.col(2);
  const Vec3 e2 = e1.cross(e3).normalized();
  const double flex = std::atan2(xF.cross(e2).dot(e1), xF.dot(e2));
  const double add = std::asin(-e1.dot(e3));
  const double rotation = std::atan2(e2.cross(xT).dot(e3), e2.dot(xT));
  return {flex, add, rotation};
}

TEST(Anatomy, JointCoordinateSystemMatchesGroodSuntayDefinitions) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  for (int i = 0; i < 500; ++i) {
    const Vec3 a(3.0 * U(rng), 1.3 * U(rng), 3.0 * U(rng));  // |adduction| < 75 deg
    const Mat3 R = rot(1, a[0]) * rot(0, a[1]) * rot(2, a[2]);
    const Vec3 right = kneeAngles(R, Side::Right), left = kneeAngles(R, Side::Left);
    const Vec3 gs = groodSuntay(R);
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(std::remainder(right[k] - gs[k], 2 * kPi), 0.0, 1e-9) << i << " " << k;
      EXPECT_NEAR(std::remainder(right[k] - a[k], 2 * kPi), 0.0, 1e-9) << i << " " << k;
    }
    EXPECT_NEAR(left[0], right[0], 1e-12);  // flexion: same sign on both knees
    EXPECT_NEAR(left[1], -right[1], 1e-12);
    EXPECT_NEAR(left[2], -right[2], 1e-12);
  }
  // The signs: flexion moves the distal tibia backwards (-x); right-knee
  // adduction (varus) moves it medially (+y = left); internal rotation turns
  // the tibia's front medially.
  const Vec3 distal = -Vec3::UnitZ();
  EXPECT_LT((rot(1, 0.3) * distal).x(), 0.0);
  EXPECT_GT(kneeAngles(rot(1, 0.3), Side::Right)[0], 0.0);
  EXPECT_GT((rot(0, 0.1) * distal).y(), 0.0);
  EXPECT_GT(kneeAngles(rot(0, 0.1), Side::Right)[1], 0.0);
  EXPECT_GT((rot(2, 0.1) * Vec3::UnitX()).y(), 0.0);
  EXPECT_GT(kneeAngles(rot(2, 0.1), Side::Right)[2], 0.0);
  EXPECT_EQ(parseSide("Left"), Side::Left);
  EXPECT_THROW(parseSide("middle"), InputError);
}

sim::Simulation gait(unsigned long long seed, bool vary, double duration = 90.0,
                     const std::string& motion = "gait") {
  sim::SimulationOptions o;
  o.motion = motion;
  o.seed = seed;
  o.vary = vary;
  o.duration_s = duration;
  return sim::simulate(o);
}

KneeCalibrationInput trueInput(const sim::Simulation& s) {
  KneeCalibrationInput in;
  for (std::size_t k = 0; k < s.trial.size(); ++k) in.q_S1S2.push_back(s.q_S1S2(k));
  in.r1 = s.r1;
  in.r2 = s.r2;
  in.acc_bias1 = s.acc_bias1;
  in.acc_bias2 = s.acc_bias2;
  in.gyr_bias1 = s.gyr_bias1_start;
  in.gyr_bias2 = s.gyr_bias2_start;
  return in;
}

double axisErrorDeg(const Vec3& a, const Vec3& b) {
  return std::acos(std::min(1.0, std::abs(a.normalized().dot(b.normalized())))) * kDegPerRad;
}

Vec3 rmseDeg(const std::vector<Vec3>& est, const std::vector<Vec3>& truth) {
  Vec3 s = Vec3::Zero();
  for (std::size_t k = 0; k < est.size(); ++k) s += (est[k] - truth[k]).cwiseAbs2();
  return (s / static_cast<double>(est.size())).cwiseSqrt();
}

TEST(Anatomy, CalibrationRecoversTheSimulatedKnee) {
  // The fixed set-up (knee ab/adduction 2 deg, rotation 5.7 deg), the true
  // relative orientation: what the calibration itself adds.
  const auto s = gait(2, false);
  KneeCalibrationOptions o;
  o.side = Side::Left;  // the simulated leg
  const KneeCalibration c = calibrateKnee(s.trial, trueInput(s), o);
  EXPECT_EQ(c.pose_source, "still start");
  EXPECT_LT(axisErrorDeg(c.q_S1F * Vec3::UnitZ(), s.q_S1F * Vec3::UnitZ()), 0.5);  // long axes
  EXPECT_LT(axisErrorDeg(c.q_S2T * Vec3::UnitZ(), s.q_S2T * Vec3::UnitZ()), 0.5);
  EXPECT_LT(axisErrorDeg(c.j1, s.q_S1F * Vec3::UnitY()), 2.0) << c.j1.transpose();
  EXPECT_LT(axisErrorDeg(c.j2, s.q_S2T * Vec3::UnitY()), 2.0);
  EXPECT_GT(c.j1.dot(s.q_S1F * Vec3::UnitY()), 0.0) << "sign: flexion positive";
  std::vector<Vec3> est;
  for (std::size_t k = 0; k < s.trial.size(); ++k) est.push_back(kneeAnglesDeg(s.q_S1S2(k), c));
  const Vec3 e = rmseDeg(est, s.anatomical_deg);
  EXPECT_LT(e[0], 0.5) << e.transpose();
  EXPECT_LT(e[1], 1.0) << e.transpose();
  EXPECT_LT(e[2], 1.0) << e.transpose();
  // Mirrored: the same data called a right knee flips adduction and rotation.
  o.side = Side::Right;
  const KneeCalibration cr = calibrateKnee(s.trial, trueInput(s), o);
  const Vec3 a = kneeAnglesDeg(s.q_S1S2(3000), c), b = kneeAnglesDeg(s.q_S1S2(3000), cr);
  EXPECT_NEAR(a[0], b[0], 1e-9);
  EXPECT_NEAR(a[1], -b[1], 1e-9);
  EXPECT_NEAR(a[2], -b[2], 1e-9);
  const Json j = kneeCalibrationJson(c);
  EXPECT_EQ(j.at("side").get<std::string>(), "left");
  EXPECT_TRUE(j.at("flexion_axis").contains("split_half_deg"));
}

TEST(Anatomy, TibiaFrameWithoutThePoseOrientation) {
  // A filter's pose orientation is its least certain: the tibia frame then
  // comes from the same posture later (the gait's standing pauses), or from
  // gravity and the axis in S2.
  for (double duration : {90.0, 14.0}) {
    const auto s = gait(2, false, duration);
    KneeCalibrationInput in = trueInput(s);
    in.pose_orientation_reliable = false;
    for (std::size_t k = 0; k < 300; ++k) in.q_S1S2[k] = quatExp(Vec3(0.1, -0.2, 0.15)) * in.q_S1S2[k];
    KneeCalibrationOptions o;
    o.side = Side::Left;
    const KneeCalibration c = calibrateKnee(s.trial, in, o);
    if (duration > 20.0) {
      EXPECT_EQ(c.tibia_frame.rfind("carried through the pose's posture at", 0), 0u) << c.tibia_frame;
      EXPECT_LT(axisErrorDeg(c.j2, s.q_S2T * Vec3::UnitY()), 1.0);
    } else {
      EXPECT_EQ(c.tibia_frame, "gravity and axis in S2");
      EXPECT_LT(axisErrorDeg(c.j2, s.q_S2T * Vec3::UnitY()), 3.0);
      // With the estimate's sigma (a filter's: large while it starts, small
      // once settled): the pose's orientation carried back by the gyros from
      // where it settled (the first sample after the 5-s pose), the tibia
      // frame as good as through a true pose.
      in.sigma_rel.assign(s.trial.size(), Vec3::Constant(0.002));
      for (std::size_t k = 0; k < 300; ++k) in.sigma_rel[k] = Vec3::Constant(0.1);
      const KneeCalibration b = calibrateKnee(s.trial, in, o);
      EXPECT_EQ(b.tibia_frame.rfind("carried back by the gyros from 5.2 s", 0), 0u) << b.tibia_frame;
      EXPECT_LT(axisErrorDeg(b.j2, s.q_S2T * Vec3::UnitY()), 0.5);
      EXPECT_LT(test::angleDeg(b.q_S2T, s.q_S2T), test::angleDeg(c.q_S2T, s.q_S2T));
      const KneeCalibration truth = calibrateKnee(s.trial, trueInput(s), o);
      EXPECT_LT(test::angleDeg(b.q_S2T, truth.q_S2T), 0.2);
    }
    EXPECT_LT(axisErrorDeg(c.q_S2T * Vec3::UnitZ(), s.q_S2T * Vec3::UnitZ()), 0.5);
  }
}

TEST(Anatomy, PoseMustBeAnUprightStand) {
  // Chair rises start seated: the still start is no standing pose.
  const auto s = gait(1, false, 60.0, "chair");
  KneeCalibrationOptions o;
  o.side = Side::Left;
  try {
    calibrateKnee(s.trial, trueInput(s), o);
    FAIL() << "a seated pose was accepted";
  } catch (const EstimationError& e) {
    EXPECT_NE(std::string(e.what()).find("not an upright stand"), std::string::npos) << e.what();
    EXPECT_EQ(e.setting(), Setting::CalibPose);
  }
  // A standing window of the fixed chair set-up (risen by 7 s, seated again after 10.5 s).
  o.pose = std::make_pair(7.5, 10.0);
  const KneeCalibration c = calibrateKnee(s.trial, trueInput(s), o);
  EXPECT_EQ(c.pose_source, "given");
  EXPECT_LT(c.thigh_vector_deg, 45.0);
  // Any pose, as asked: a warning instead.
  o.pose.reset();
  o.require_upright = false;
  const KneeCalibration any = calibrateKnee(s.trial, trueInput(s), o);
  ASSERT_FALSE(any.warnings.empty());
  EXPECT_NE(any.warnings[0].find("not an upright stand"), std::string::npos);
  // A window outside the trial.
  o.pose = std::make_pair(100.0, 101.0);
  EXPECT_THROW(calibrateKnee(s.trial, trueInput(s), o), InputError);
}

TEST(Anatomy, AKneeThatDoesNotMoveHasNoAxis) {
  sim::SimulationOptions o;
  o.duration_s = 20.0;
  auto s = sim::simulate(o);
  for (Eigen::Index k = 0; k < s.trial.gyr1.cols(); ++k) {  // the still start's signals throughout
    s.trial.gyr1.col(k) = s.trial.gyr1.col(k % 400);
    s.trial.gyr2.col(k) = s.trial.gyr2.col(k % 400);
    s.trial.acc1.col(k) = s.trial.acc1.col(k % 400);
    s.trial.acc2.col(k) = s.trial.acc2.col(k % 400);
  }
  KneeCalibrationInput in = trueInput(s);
  for (auto& q : in.q_S1S2) q = in.q_S1S2[0];
  KneeCalibrationOptions ko;
  try {
    calibrateKnee(s.trial, in, ko);
    FAIL();
  } catch (const EstimationError& e) {
    EXPECT_NE(std::string(e.what()).find("barely moves"), std::string::npos) << e.what();
  }
}

TEST(Anatomy, HeelStrikesMatchTheSimulatedOnes) {
  for (unsigned long long seed : {4ULL, 9ULL}) {
    const auto s = gait(seed, true, 120.0);
    const GaitEvents ev = detectGaitEvents(s.trial);
    ASSERT_EQ(ev.boundary, "heel strike");
    const double rate = s.trial.rate_hz;
    std::size_t full = 0;
    for (std::size_t i = 0; i < s.heel_strikes_s.size(); ++i) {
      if (s.heel_strike_amplitude[i] < 0.95) continue;
      if (s.heel_strikes_s[i] > s.trial.t.back() - 0.5) continue;  // the filters' edge
      ++full;
      double best = 1e9;
      for (std::size_t k : ev.heel_strikes) best = std::min(best, std::abs(s.trial.t[k] - s.heel_strikes_s[i]));
      EXPECT_LE(best * rate, 2.0) << "seed " << seed << " strike at " << s.heel_strikes_s[i];
    }
    EXPECT_GT(full, 60u);
    // Every detection while walking is a true strike.
    for (std::size_t k : ev.heel_strikes) {
      double best = 1e9;
      for (double h : s.heel_strikes_s) best = std::min(best, std::abs(s.trial.t[k] - h));
      EXPECT_LE(best * rate, 2.0) << "seed " << seed << " extra strike at " << s.trial.t[k];
    }
    // Cycles of the true anatomical angles: means and ranges.
    const GaitCycles gc = gaitCycles(s.trial, s.anatomical_deg);
    EXPECT_GE(gc.begin.size() + 2, full);  // and the strides of lower amplitude
    EXPECT_LE(gc.begin.size(), s.heel_strikes_s.size());
    EXPECT_GT(gc.rom_mean_deg[0], 30.0);
    EXPECT_NEAR(gc.cadence_steps_min, 120.0 / gc.stride_mean_s, 1e-9);
    const Json j = gaitCyclesJson(gc, s.trial.t);
    EXPECT_EQ(j.at("mean_cycle_deg").size(), 101u);
  }
}

TEST(Anatomy, NoGaitIsAnError) {
  const auto s = gait(1, false, 60.0, "robot");
  std::vector<Vec3> a(s.trial.size(), Vec3::Zero());
  std::string warning;
  const Json j = gaitReport(s.trial, a, &warning);
  // The robot's eight repeats, but whatever is found there is not a gait
  // with impacts: no heel strikes.
  if (j.contains("error")) {
    EXPECT_FALSE(warning.empty());
  } else {
    EXPECT_EQ(j.at("boundary").get<std::string>(), "mid-swing");
  }
  sim::SimulationOptions o;
  o.duration_s = 20.0;
  auto still = sim::simulate(o);
  for (Eigen::Index k = 0; k < still.trial.gyr2.cols(); ++k) {
    still.trial.gyr2.col(k) = still.trial.gyr2.col(k % 400);
    still.trial.acc2.col(k) = still.trial.acc2.col(k % 400);
  }
  EXPECT_THROW(detectGaitEvents(still.trial), EstimationError);
}

TEST(Anatomy, OpenSimFilesRoundTrip) {
  TempDir d;
  std::mt19937_64 rng(3);
  std::normal_distribution<double> N(0.0, 1.0);
  std::vector<double> t;
  std::vector<std::vector<Quat>> q(2);
  std::vector<std::vector<double>> cols(3);
  for (int k = 0; k < 250; ++k) {
    t.push_back(k * 0.01);
    for (auto& c : q) c.push_back(Quat(N(rng), N(rng), N(rng), N(rng)).normalized());
    for (auto& c : cols) c.push_back(100.0 * N(rng));
  }
  test::writeText(d.file("a.sto"), formatOpenSenseOrientations(100.0, t, {"femur_r_imu", "tibia_r_imu"}, q));
  test::writeText(d.file("a.mot"), formatOpenSimMotion("knee", t, {"knee_angle_r", "b", "c"}, cols));
  const OpenSimTable sto = readOpenSimTable(d.file("a.sto"));
  EXPECT_EQ(sto.header.at("DataType"), "Quaternion");
  EXPECT_EQ(sto.header.at("DataRate"), "100.000000");
  EXPECT_EQ(sto.header.at("version"), "3");
  EXPECT_TRUE(sto.header.count("OpenSimVersion"));
  ASSERT_EQ(sto.labels.size(), 3u);
  EXPECT_EQ(sto.labels[1], "femur_r_imu");
  for (int j = 0; j < 2; ++j) {
    const auto back = sto.quaternions(sto.labels[static_cast<std::size_t>(j) + 1]);
    ASSERT_EQ(back.size(), t.size());
    for (std::size_t k = 0; k < t.size(); ++k) {
      EXPECT_LT(smallAngle(back[k], q[static_cast<std::size_t>(j)][k]), 1e-9);
    }
  }
  const OpenSimTable mot = readOpenSimTable(d.file("a.mot"));
  EXPECT_EQ(mot.name, "knee");
  EXPECT_EQ(mot.header.at("inDegrees"), "yes");
  EXPECT_EQ(mot.header.at("nColumns"), "4");
  const auto k = mot.numbers("knee_angle_r");
  for (std::size_t i = 0; i < t.size(); ++i) EXPECT_NEAR(k[i], cols[0][i], 1e-9 * std::abs(cols[0][i]) + 1e-12);
  EXPECT_NEAR(mot.numbers("time")[7], 0.07, 1e-12);
  // Malformed files name the line.
  test::writeText(d.file("b.sto"), "DataRate=100\ntime\tx\n0\t1,0,0,0\n");
  EXPECT_THROW(readOpenSimTable(d.file("b.sto")), InputError);
  test::writeText(d.file("c.sto"), "DataRate=100\nendheader\ntime\tx\n0\t1,0,0,0\n0.01\n");
  try {
    readOpenSimTable(d.file("c.sto"));
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(e.line(), 5);
  }
  test::writeText(d.file("e.sto"), "endheader\ntime\tx\n0\t1,0,0\n");
  EXPECT_THROW(readOpenSimTable(d.file("e.sto")).quaternions("x"), InputError);
}

TEST(Anatomy, LevellingRotationPutsGravityUp) {
  const auto s = gait(1, false, 30.0);
  const Quat tilt = quatExp(Vec3(0.3, -0.2, 0.7));
  std::vector<Quat> q1, q2;
  for (std::size_t k = 0; k < s.trial.size(); ++k) {
    q1.push_back(tilt * s.q_GS1[k]);
    q2.push_back(tilt * s.q_GS2[k]);
  }
  const Quat q_LG = levellingRotation(s.trial, q1, q2);
  // The levelled still start: sensor 1's specific force along +z.
  const Vec3 up = (q_LG * q1[10]) * Vec3(s.trial.acc1.col(10));
  EXPECT_LT(axisErrorDeg(up, Vec3::UnitZ()), 0.5);
  EXPECT_GT(up.z(), 0.0);
}

TEST(Anatomy, AnglesCsvCarriesTheAnatomicalColumns) {
  TempDir d;
  AnglesTable tab;
  for (int k = 0; k < 20; ++k) {
    tab.t.push_back(k * 0.01);
    tab.q_S1S2.push_back(quatExp(Vec3(0.01 * k, 0.0, 0.0)));
    tab.anatomical_deg.emplace_back(k, -k, 0.5 * k);
    tab.anatomical_sigma_deg.emplace_back(0.1, 0.2, 0.3);
  }
  writeAnglesCsv(d.file("a.csv"), tab);
  const std::string text = test::readText(d.file("a.csv"));
  EXPECT_NE(text.find(",flexion_deg,adduction_deg,rotation_deg,sigma_flexion_deg,"
                      "sigma_adduction_deg,sigma_rotation_deg\n"),
            std::string::npos);
  const AnglesTable back = readAnglesCsv(d.file("a.csv"));
  ASSERT_EQ(back.anatomical_deg.size(), 20u);
  EXPECT_NEAR(back.anatomical_deg[7][1], -7.0, 1e-9);
  // Evaluated against itself and against an offset copy.
  AnatomicalReference ref;
  ref.t = tab.t;
  for (const auto& a : tab.anatomical_deg) ref.angles_deg.push_back(a + Vec3(1.0, 0.0, -2.0));
  const AnatomicalEvaluation e = evaluateAnatomical(back, ref);
  EXPECT_EQ(e.used, 20u);
  EXPECT_NEAR(e.offset_deg[0], -1.0, 1e-9);
  EXPECT_NEAR(e.offset_deg[2], 2.0, 1e-9);
  EXPECT_NEAR(e.rmse_deg[2], 2.0, 1e-9);
  EXPECT_LT(e.rmse_offset_removed_deg.maxCoeff(), 1e-6);
}

// --- the command line -------------------------------------------------------

class AnatomyCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir;
    const auto r = runJointkin("-q simulate gait --vary --seed 5 --duration 60 -o " +
                               quoted(dir_->file("g")));
    ASSERT_EQ(r.exit_code, 0) << r.err;
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  static TempDir* dir_;
};
TempDir* AnatomyCli::dir_ = nullptr;

TEST_F(AnatomyCli, OptionsAreChecked) {
  const std::string trial = quoted(dir_->file("g.csv"));
  auto r = runJointkin("smooth " + trial + " --anatomical -o " + quoted(dir_->file("x.csv")));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--anatomical needs --side left or right"), std::string::npos) << r.err;
  r = runJointkin("smooth " + trial + " --side left");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--side needs --anatomical"), std::string::npos) << r.err;
  r = runJointkin("smooth " + trial + " --anatomical --side left --calib-pose 3:1");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--calib-pose"), std::string::npos) << r.err;
  r = runJointkin("smooth " + trial + " --anatomical --side left --calib-pose 500:501 -o " +
                  quoted(dir_->file("x.csv")));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--calib-pose: the pose 500.0:501.0 s holds 0 samples"), std::string::npos) << r.err;
  r = runJointkin("filter --online --anatomical --side left", dir_->file("g.csv"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("does not work with --online"), std::string::npos) << r.err;
  r = runJointkin("smooth " + trial + " --format opensim");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_FALSE(test::fs::exists(dir_->file("x.csv")));
}

TEST_F(AnatomyCli, SmoothAnatomicalAgainstTruthAndOpenSimExport) {
  const std::string trial = quoted(dir_->file("g.csv"));
  const std::string out = dir_->file("g_s.csv"), rep = dir_->file("g_s.json");
  auto r = runJointkin("-q smooth " + trial + " --anatomical --side left --gait -o " + quoted(out) +
                       " --report " + quoted(rep));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Json report = json::parseFile(rep);
  EXPECT_EQ(report.at("anatomical").at("side").get<std::string>(), "left");
  EXPECT_GE(report.at("gait").at("cycles").get<double>(), 30);
  r = runJointkin("-q evaluate --anatomical " + quoted(out) + " --ref " + quoted(dir_->file("g_truth.csv")));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Json ev = json::parse(r.out).at("anatomical");
  EXPECT_LT(ev.at("rmse_deg").at("flexion").get<double>(), 1.0) << r.out;
  EXPECT_LT(ev.at("rmse_deg").at("adduction").get<double>(), 4.0) << r.out;
  EXPECT_LT(ev.at("rmse_deg").at("rotation").get<double>(), 3.0) << r.out;
  EXPECT_FALSE(ev.contains("warnings")) << r.out;
  // The simulated leg is a left one: told right, the adduction and rotation
  // come out with their signs turned, and evaluate says so (exit 0).
  const std::string right = dir_->file("g_right.csv");
  r = runJointkin("-q smooth " + trial + " --anatomical --side right -o " + quoted(right));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = runJointkin("evaluate --anatomical " + quoted(right) + " --ref " + quoted(dir_->file("g_truth.csv")));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("fit the reference far better with their signs turned"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("(--side)"), std::string::npos) << r.err;
  const Json evr = json::parse(r.out).at("anatomical");
  EXPECT_LT(evr.at("rmse_other_side_deg").at("rotation").get<double>(),
            0.5 * evr.at("rmse_deg").at("rotation").get<double>()) << r.out;
  // cycles --gait on the angles and the trial.
  r = runJointkin("-q cycles --gait " + quoted(out) + " --trial " + trial);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(json::parse(r.out).at("cycles").get<double>(), report.at("gait").at("cycles").get<double>());
  r = runJointkin("-q cycles --gait " + quoted(out));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--trial"), std::string::npos) << r.err;
  // cycles --anatomical: the repetitions of the flexion, without the trial.
  r = runJointkin("-q cycles --anatomical --skip 6 " + quoted(out));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Json cyc = json::parse(r.out);
  EXPECT_EQ(cyc.at("peak_axis").get<std::string>(), "flexion");
  EXPECT_GT(cyc.at("cycles").get<double>(), 30);
  EXPECT_TRUE(cyc.at("mean_sigma_deg").contains("adduction"));
  r = runJointkin("-q cycles --anatomical --axis x " + quoted(out));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("flexion, adduction or rotation"), std::string::npos) << r.err;
  r = runJointkin("-q cycles --anatomical " + quoted(dir_->file("g_truth.csv")));
  EXPECT_EQ(r.exit_code, 0) << "the truth CSV carries the anatomical columns too: " << r.err;
  // OpenSim: the .sto's orientations give the angles CSV's q_S1S2.
  const std::string mot = dir_->file("g_m.mot");
  r = runJointkin("-q smooth " + trial + " --anatomical --side left --format opensim -o " + quoted(mot));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(test::readText(dir_->file("g_m.csv")), test::readText(out)) << "the angles CSV beside the .mot";
  const OpenSimTable sto = readOpenSimTable(dir_->file("g_m_orientations.sto"));
  const auto femur = sto.quaternions("femur_l_imu"), tibia = sto.quaternions("tibia_l_imu");
  const AnglesTable angles = readAnglesCsv(out);
  ASSERT_EQ(femur.size(), angles.q_S1S2.size());
  double worst = 0.0;
  for (std::size_t k = 0; k < femur.size(); ++k) {
    worst = std::max(worst, smallAngle(femur[k].conjugate() * tibia[k], angles.q_S1S2[k]));
  }
  EXPECT_LT(worst, 1e-8);  // the angles CSV has 10 digits, the .sto 15
  const OpenSimTable m = readOpenSimTable(mot);
  const auto flex = m.numbers("knee_angle_l");
  for (std::size_t k = 0; k < flex.size(); k += 97) {
    EXPECT_NEAR(flex[k], angles.anatomical_deg[k][0], 1e-7);
  }
  // -o NAME.csv with --format opensim: the angles CSV there (it held the
  // .mot's text, which OpenSim, reading by the extension, rejects), NAME.mot
  // and NAME_orientations.sto beside it.
  const std::string csv = dir_->file("g_os.csv");
  r = runJointkin("-q smooth " + trial + " --anatomical --side left --format opensim -o " + quoted(csv));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(test::readText(csv), test::readText(out));
  EXPECT_EQ(test::readText(dir_->file("g_os.mot")), test::readText(mot));
  EXPECT_TRUE(std::filesystem::exists(dir_->file("g_os_orientations.sto")));
  // A .mot whose CSV would be the trial itself is refused before the run.
  const std::string trial_text = test::readText(dir_->file("g.csv"));
  r = runJointkin("-q smooth " + trial + " --anatomical --side left --format opensim -o " +
                  quoted(dir_->file("g.mot")));
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_EQ(test::readText(dir_->file("g.csv")), trial_text);
  EXPECT_FALSE(std::filesystem::exists(dir_->file("g.mot")));
}

// --format opensim faces the subject along OpenSim's +X: in the exported
// orientations the simulation's true femur frame has its anterior axis along
// +x at the knee calibration's pose, whatever the mounting and the starting
// heading (six randomised set-ups). Before, the orientations kept jointkin's
// internal heading (sensor 1's at the start): 5-41 deg off on these seeds.
TEST(AnatomyOpenSim, OrientationsFaceTheSubjectAlongX) {
  TempDir d;
  for (int seed = 1; seed <= 6; ++seed) {
    const std::string g = d.file("g" + std::to_string(seed));
    auto r = runJointkin("-q simulate gait --vary --duration 30 --seed " + std::to_string(seed) +
                         " -o " + quoted(g));
    ASSERT_EQ(r.exit_code, 0) << r.err;
    r = runJointkin("-q smooth " + quoted(g + ".csv") + " --anatomical --side left --format opensim -o " +
                    quoted(g + "_s.csv") + " --report " + quoted(g + "_s.json"));
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const Json truth = json::parseFile(g + ".json"), rep = json::parseFile(g + "_s.json");
    const Quat q_S1F = json::toQuat(truth.at("anatomical").at("q_S1F"), "q_S1F");
    const double t_pose = rep.at("opensim").at("heading_time_s").get<double>();
    const OpenSimTable sto = readOpenSimTable(g + "_s_orientations.sto");
    const auto femur = sto.quaternions("femur_l_imu");
    const auto k = static_cast<std::size_t>(std::lround(t_pose * 100.0));
    ASSERT_LT(k, femur.size());
    const Vec3 anterior = femur[k] * (q_S1F * Vec3::UnitX());
    const double heading = std::atan2(anterior.y(), anterior.x()) * kDegPerRad;
    EXPECT_LT(std::abs(heading), 5.0) << "seed " << seed << ": the true femur faces " << heading
                                      << " deg from +x";
    EXPECT_LT(std::abs(anterior.z()), 0.1) << "seed " << seed << ": levelled";
  }
}

// OpenSense's setup files: the placer calibrates on one row, the knee
// calibration's pose (IMUPlacer takes its file's first row as the default
// pose), with no heading correction and jointkin's z up turned to OpenSim's
// y up; IK tracks the whole orientations file with the placer's model. Every
// file a setup names is written beside it (OpenSim opens them from the
// working directory), and the calibration row is the orientations' row there.
TEST(AnatomyOpenSim, SetupFilesForOpenSenseNameTheFilesWritten) {
  TempDir d;
  const std::string g = d.file("walk");
  ASSERT_EQ(runJointkin("-q simulate gait --duration 30 -o " + quoted(g)).exit_code, 0);
  const auto r = runJointkin("-q smooth " + quoted(g + ".csv") + " --anatomical --side left --format opensim --report " +
                             quoted(d.file("r.json")));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string placer = test::readText(g + "_smooth_imu_placer.xml"), ik = test::readText(g + "_smooth_imu_ik.xml");
  auto element = [](const std::string& xml, const std::string& tag) {
    const auto a = xml.find("<" + tag + ">"), b = xml.find("</" + tag + ">");
    EXPECT_NE(a, std::string::npos) << tag;
    return a == std::string::npos || b == std::string::npos ? std::string() : xml.substr(a + tag.size() + 2, b - a - tag.size() - 2);
  };
  EXPECT_NE(placer.find("<IMUPlacer>"), std::string::npos);
  EXPECT_NE(ik.find("<IMUInverseKinematicsTool>"), std::string::npos);
  EXPECT_EQ(element(placer, "base_imu_label"), "");
  EXPECT_EQ(element(placer, "sensor_to_opensim_rotations"), "-1.5707963267948966 0 0");
  EXPECT_EQ(element(ik, "sensor_to_opensim_rotations"), "-1.5707963267948966 0 0");
  EXPECT_EQ(element(placer, "output_model_file"), element(ik, "model_file"));
  EXPECT_EQ(element(ik, "orientations_file"), "walk_smooth_orientations.sto");
  EXPECT_EQ(element(ik, "time_range"), "0 29.99");
  const std::string cal_name = element(placer, "orientation_file_for_calibration");
  EXPECT_EQ(cal_name, "walk_smooth_calibration_orientations.sto");
  const OpenSimTable cal = readOpenSimTable(d.file(cal_name)), all = readOpenSimTable(g + "_smooth_orientations.sto");
  ASSERT_EQ(cal.rows.size(), 1u);
  EXPECT_EQ(cal.labels, all.labels);
  const Json rep = json::parseFile(d.file("r.json"));
  const double t_pose = rep.at("opensim").at("heading_time_s").get<double>();
  EXPECT_NEAR(cal.numbers("time")[0], t_pose, 1e-9);
  const auto k = static_cast<std::size_t>(std::lround(t_pose * 100.0));
  EXPECT_EQ(cal.rows[0], all.rows[k]);
  EXPECT_EQ(rep.at("opensim").at("imu_placer_setup").get<std::string>(), g + "_smooth_imu_placer.xml");
}

// OpenSense's logic on the files jointkin writes, emulated: the orientations
// turned by sensor_to_opensim_rotations (IMUPlacer and IMU IK left-multiply
// every orientation, OpenSenseUtilities::rotateOrientationTable); IMUPlacer's
// offset of each IMU from its body, R_FB = R_GB(default pose)^T R_GI(first
// row of the calibration file), with Rajagopal's default pose taken as body
// frames along ground (X anterior, Y up, Z right); then each body from its
// IMU, R_GB(t) = R_GI(t) R_FB^T, and the knee's flexion as IK reads it for a
// knee that turns about the femur's Z: minus the angle of R_femur^T R_tibia
// about Z (Rajagopal's knee_angle, flexion positive, moves the foot back).
// Against jointkin's own .mot, 20 random mountings and starting headings.
TEST(AnatomyOpenSim, OpenSensesKneeAngleFollowsJointkinsMotion) {
  TempDir d;
  for (const char* kind : {"", " --limb"}) {  // two sensors; pelvis, thigh, shank, foot
    std::vector<double> rms_all;
    for (int seed = 1; seed <= 20; ++seed) {
      const std::string g = d.file("g" + std::to_string(seed) + (*kind ? "l" : ""));
      ASSERT_EQ(runJointkin("-q simulate gait" + std::string(kind) + " --vary --duration 30 --seed " +
                            std::to_string(seed) + " -o " + quoted(g)).exit_code, 0);
      const auto r = runJointkin("-q smooth " + quoted(g + ".csv") + " --anatomical --side left --format opensim -o " +
                                 quoted(g + "_s.csv"));
      ASSERT_EQ(r.exit_code, 0) << r.err;
      const OpenSimTable sto = readOpenSimTable(g + "_s_orientations.sto");
      const OpenSimTable cal = readOpenSimTable(g + "_s_calibration_orientations.sto");
      const OpenSimTable mot = readOpenSimTable(g + "_s.mot");
      const Eigen::Matrix3d R_so = Eigen::AngleAxisd(-1.5707963267948966, Vec3::UnitX()).toRotationMatrix();
      // R_FB = I^T R_GI(first calibration row): the default pose's bodies along ground.
      const Eigen::Matrix3d R_FB_f = R_so * cal.quaternions("femur_l_imu")[0].toRotationMatrix();
      const Eigen::Matrix3d R_FB_t = R_so * cal.quaternions("tibia_l_imu")[0].toRotationMatrix();
      const auto femur = sto.quaternions("femur_l_imu"), tibia = sto.quaternions("tibia_l_imu");
      const auto flexion = mot.numbers("knee_angle_l");
      ASSERT_EQ(femur.size(), flexion.size());
      double sum = 0.0;
      for (std::size_t k = 0; k < femur.size(); ++k) {
        const Eigen::Matrix3d B_f = R_so * femur[k].toRotationMatrix() * R_FB_f.transpose();
        const Eigen::Matrix3d B_t = R_so * tibia[k].toRotationMatrix() * R_FB_t.transpose();
        const Eigen::Matrix3d rel = B_f.transpose() * B_t;
        const double e = -std::atan2(rel(1, 0), rel(0, 0)) * kDegPerRad - flexion[k];
        sum += e * e;
      }
      const double rms = std::sqrt(sum / static_cast<double>(femur.size()));
      rms_all.push_back(rms);
      EXPECT_LT(rms, 1.5) << "seed " << seed << kind << ": OpenSense's knee_angle_l " << rms
                          << " deg RMS from jointkin's";
    }
    std::sort(rms_all.begin(), rms_all.end());
    std::cout << "OpenSense emulation" << kind << ", knee_angle_l against jointkin's .mot over 20 seeds: median "
              << rms_all[10] << ", max " << rms_all.back() << " deg RMS\n";
  }
}

TEST_F(AnatomyCli, AKneeCalibrationIsReusedFromAReport) {
  const std::string trial = quoted(dir_->file("g.csv"));
  const std::string a = dir_->file("kc_a.csv"), rep = dir_->file("kc_a.json"), b = dir_->file("kc_b.csv");
  ASSERT_EQ(runJointkin("-q smooth " + trial + " --anatomical --side left -o " + quoted(a) +
                        " --report " + quoted(rep)).exit_code, 0);
  auto r = runJointkin("-q smooth " + trial + " --anatomical --side left --knee-calibration " +
                       quoted(rep) + " -o " + quoted(b) + " --report " + quoted(dir_->file("kc_b.json")));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(test::readText(a), test::readText(b)) << "the same frames give the same angles";
  const Json rb = json::parseFile(dir_->file("kc_b.json"));
  EXPECT_EQ(rb.at("anatomical").at("pose").at("source").get<std::string>(), "given: " + rep);
  // The wrong knee, a file that is no calibration, the calibration as an output.
  r = runJointkin("smooth " + trial + " --anatomical --side right --knee-calibration " + quoted(rep) +
                  " -o " + quoted(dir_->file("kc_c.csv")));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("left knee, not a right one"), std::string::npos) << r.err;
  test::writeText(dir_->file("no.json"), "{\"anatomical\": {\"side\": \"left\"}}\n");
  r = runJointkin("smooth " + trial + " --anatomical --side left --knee-calibration " +
                  quoted(dir_->file("no.json")));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("not a knee calibration: no \"q_S1F\""), std::string::npos) << r.err;
  r = runJointkin("smooth " + trial + " --anatomical --side left --knee-calibration " + quoted(rep) +
                  " --report " + quoted(rep));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("refusing to overwrite"), std::string::npos) << r.err;
  r = runJointkin("smooth " + trial + " --knee-calibration " + quoted(rep));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_FALSE(test::fs::exists(dir_->file("kc_c.csv")));
}

TEST_F(AnatomyCli, SeatedStartIsExitCode1WithNoOutput) {
  const std::string pre = dir_->file("chair");
  ASSERT_EQ(runJointkin("-q simulate chair --duration 40 -o " + quoted(pre)).exit_code, 0);
  const std::string out = dir_->file("chair_s.csv");
  auto r = runJointkin("smooth " + quoted(pre + ".csv") + " --anatomical --side left -o " + quoted(out));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("not an upright stand"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("--calib-pose"), std::string::npos) << r.err;
  EXPECT_FALSE(test::fs::exists(out));
  r = runJointkin("-q smooth " + quoted(pre + ".csv") +
                  " --anatomical --side left --calib-pose 7.5:10 -o " + quoted(out));
  EXPECT_EQ(r.exit_code, 0) << r.err;
}

TEST_F(AnatomyCli, BatchSummaryCarriesGaitCyclesAndRange) {
  const std::string study = dir_->file("study");
  test::fs::create_directories(study + "/s01");
  test::fs::copy_file(dir_->file("g.csv"), study + "/s01/walk.csv");
  auto r = runJointkin("batch " + quoted(study) + " --anatomical");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--side"), std::string::npos) << r.err;
  r = runJointkin("batch " + quoted(study) + " --anatomical --side left --calib-pose 5-8");
  EXPECT_EQ(r.exit_code, 2) << "a bad pose fails before any trial runs";
  EXPECT_NE(r.err.find("--calib-pose: '5-8'"), std::string::npos) << r.err;
  EXPECT_FALSE(test::fs::exists(study + "/jointkin_smooth"));
  r = runJointkin("-q batch " + quoted(study) + " --anatomical --side left -j 1");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string csv = test::readText(study + "/jointkin_smooth/summary.csv");
  const auto header = csv.substr(0, csv.find('\n'));
  EXPECT_NE(header.find(",status,gait_cycles,flexion_rom_deg,flexion_peak_deg"), std::string::npos) << header;
  const auto row = csv.substr(csv.find('\n') + 1);
  // The last three cells are numbers: ~60 strides in 60 s, a range of tens of degrees.
  const auto fields = splitFields(row.substr(0, row.find('\n')), ',');
  ASSERT_GE(fields.size(), 3u);
  EXPECT_GT(std::stod(fields[fields.size() - 3]), 30.0) << row;
  EXPECT_GT(std::stod(fields[fields.size() - 2]), 20.0) << row;
}

}  // namespace
}  // namespace jointkin
