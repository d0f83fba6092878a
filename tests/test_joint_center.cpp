#include <ceres/gradient_checker.h>

#include <filesystem>

#include <random>

#include "jointkin/error.hpp"
#include "jointkin/estimation/joint_center.hpp"
#include "jointkin/estimation/joint_center_residuals.hpp"
#include "jointkin/estimation/vector_priors.hpp"
#include "jointkin/io/json_file.hpp"
#include "jointkin/io/trial_csv.hpp"
#include "jointkin/model/joint_center_accel.hpp"
#include "jointkin/model/preprocess.hpp"
#include "jointkin/simulate/simulator.hpp"
#include "test_util.hpp"

namespace jointkin {
namespace {

constexpr double kTolCm = 1.0;          // simulated trials [cm]
constexpr double kTolRecordedCm = 2.0;  // recorded 3-D sets vs the measured r [cm]

sim::Simulation simulate(const std::string& motion, int dof, double duration,
                         unsigned long long seed, const std::string& grade = "good") {
  return sim::simulate(test::simOptions(motion, duration, grade, seed, 100.0, dof));
}

JointCenterResult estimate(const ImuTrial& trial, const JointCenterOptions& opt = {}) {
  return estimateJointCenter(trial, prepareTrial(trial, initialStill(trial)), opt);
}

double cm(const Vec3& v) { return 100.0 * v.norm(); }

/// Error of (r1, r2) with its component along a unit 6-vector removed.
std::pair<double, double> perpendicularCm(const JointCenterResult& r, const Vec3& t1,
                                          const Vec3& t2, const Vec6& axis) {
  Vec6 e;
  e << r.r1 - t1, r.r2 - t2;
  e -= e.dot(axis) * axis;
  return {cm(e.head<3>()), cm(e.tail<3>())};
}

TEST(JointCenterResidual, JacobiansMatchNumericDifferentiation) {
  const Vec3 w1(0.4, -1.2, 2.0), dw1(3.0, 1.0, -5.0), w2(-0.7, 0.3, 1.1), dw2(-2.0, 4.0, 0.5);
  const NormDifferenceResidual cost(Vec3(1.0, 9.0, -2.0), leverMatrix(w1, dw1),
                                    Vec3(-3.0, 8.0, 1.0), leverMatrix(w2, dw2));
  const double r1[3] = {0.1, -0.05, 0.2}, r2[3] = {-0.15, 0.02, 0.07};
  const double b1[3] = {0.02, -0.01, 0.03}, b2[3] = {-0.04, 0.0, 0.01};
  const double* params[4] = {r1, r2, b1, b2};
  ceres::NumericDiffOptions nd;
  const std::vector<const ceres::Manifold*>* euclidean = nullptr;
  ceres::GradientChecker checker(&cost, euclidean, nd);
  ceres::GradientChecker::ProbeResults results;
  EXPECT_TRUE(checker.Probe(params, 1e-7, &results)) << results.error_log;
  const ZeroMeanPrior prior(0.5);
  ceres::GradientChecker prior_checker(&prior, euclidean, nd);
  EXPECT_TRUE(prior_checker.Probe(params, 1e-9, &results)) << results.error_log;
}

TEST(JointCenterResidual, ZeroAtTheTruth) {
  const auto s = simulate("arbitrary", 3, 20.0, 1, "ideal");
  const auto prep = prepareTrial(s.trial, std::nullopt);
  double worst = 0.0;
  for (Eigen::Index k = 600; k < 1900; k += 7) {
    worst =
        std::max(worst, std::abs(jointCenterResidual(
                            s.trial.acc1.col(k), prep.gyr1.col(k), prep.dgyr1.col(k),
                            s.trial.acc2.col(k), prep.gyr2.col(k), prep.dgyr2.col(k), s.r1, s.r2)));
  }
  EXPECT_LT(worst, 0.01);  // m/s^2: only the 5-point difference's error
}

// 3-D motions: each vector within 1 cm of the truth.
TEST(JointCenter, ArbitraryMotionWithin1cm) {
  for (unsigned long long seed : {1ULL, 2ULL}) {
    const auto s = simulate("arbitrary", 3, 120.0, seed);
    const auto r = estimate(s.trial);
    EXPECT_LT(cm(r.r1 - s.r1), kTolCm) << "seed " << seed;
    EXPECT_LT(cm(r.r2 - s.r2), kTolCm) << "seed " << seed;
    EXPECT_FALSE(r.hinge);
  }
}

// The robot's 2-DoF joint moves little about its second axis: on this seed
// the fit reports near-hinge motion, and r is then determined across the
// weakest direction only (the target: within 1 cm across it).
TEST(JointCenter, RobotWithin1cm) {
  const auto s = simulate("robot", 0, 120.0, 2);
  const auto r = estimate(s.trial);
  if (r.hinge) {
    const auto [e1, e2] = perpendicularCm(r, s.r1, s.r2, r.weakest_direction);
    EXPECT_LT(e1, kTolCm);
    EXPECT_LT(e2, kTolCm);
  } else {
    EXPECT_LT(cm(r.r1 - s.r1), kTolCm);
    EXPECT_LT(cm(r.r2 - s.r2), kTolCm);
  }
}

// Gait: the knee is nearly a hinge (small varus and rotation); the error
// perpendicular to the weakest direction is within 1 cm.
TEST(JointCenter, GaitWithin1cmAcrossTheWeakDirection) {
  for (const char* grade : {"good", "consumer"}) {
    const auto s = simulate("gait", 0, 180.0, 4, grade);
    const auto r = estimate(s.trial);
    const auto [e1, e2] = perpendicularCm(r, s.r1, s.r2, r.weakest_direction);
    EXPECT_LT(e1, kTolCm) << grade;
    EXPECT_LT(e2, kTolCm) << grade;
  }
}

// A true hinge: detected, reported with its axis, and r is the closest point
// on the axis to the sensors; perpendicular to the axis within 1 cm.
TEST(JointCenter, HingeIsDetectedAndResolvedClosestToTheSensors) {
  const auto s = simulate("gait", 1, 120.0, 1);
  const auto r = estimate(s.trial);
  ASSERT_TRUE(r.hinge);
  ASSERT_FALSE(r.warnings.empty());
  Vec6 axis;
  axis << r.axis1, r.axis2;
  axis.normalize();
  const auto [e1, e2] = perpendicularCm(r, s.r1, s.r2, axis);
  EXPECT_LT(e1, kTolCm);
  EXPECT_LT(e2, kTolCm);
  // Closest to the sensors: (r1, r2) has no component along the
  // unobservable direction.
  Vec6 rr;
  rr << r.r1, r.r2;
  EXPECT_LT(std::abs(rr.dot(r.weakest_direction)), 1e-9);
  // The axes are the knee's flexion axis seen in each sensor frame: they map
  // onto each other through the true relative orientation.
  const Vec3 a2_in_s1 = s.q_S1S2(3000) * r.axis2;
  EXPECT_GT(std::abs(a2_in_s1.dot(r.axis1)), 0.99);
}

TEST(JointCenter, IndependentOfTheStartPoints) {
  const auto s = simulate("arbitrary", 3, 60.0, 3);
  JointCenterOptions a, b;
  b.start_seed = 99;
  b.starts = 3;
  const auto ra = estimate(s.trial, a), rb = estimate(s.trial, b);
  EXPECT_LT(cm(ra.r1 - rb.r1), 0.1);
  EXPECT_LT(cm(ra.r2 - rb.r2), 0.1);
}

TEST(JointCenter, StillTrialIsAnEstimationError) {
  const auto s = simulate("gait", 0, 30.0, 1);
  const ImuTrial still = s.trial.slice(0, 400);  // the first 4 s: still
  EXPECT_THROW(estimate(still), EstimationError);
}

TEST(JointCenter, LowpassKeepsTheLevelAndRemovesNoise) {
  const double rate = 100.0;
  Eigen::Matrix3Xd x(3, 2000);
  for (Eigen::Index k = 0; k < x.cols(); ++k) {
    const double t = static_cast<double>(k) / rate;
    x.col(k) = Vec3(1.0, std::sin(2 * kPi * 1.0 * t), std::sin(2 * kPi * 40.0 * t));
  }
  const auto y = lowpassZeroPhase(x, 10.0, rate);
  EXPECT_NEAR(y(0, 1000), 1.0, 1e-9);                                  // DC kept
  EXPECT_NEAR(y(1, 1000), x(1, 1000), 0.01);                           // 1 Hz kept, no delay
  EXPECT_LT(y.row(2).segment(100, 1800).cwiseAbs().maxCoeff(), 0.01);  // 40 Hz gone
}

// The automatic cut-off (cross-validated on a common yardstick): on jogging
// with heel-strike impacts it stays above the old fixed 10 Hz, which moved r
// by centimetres there; r within 1 cm; the scores are reported.
TEST(JointCenter, LowpassFollowsTheData) {
  auto o = test::simOptions("jog", 120, "good", 1);
  o.vary = true;
  const auto s = sim::simulate(o);
  const auto r = estimate(s.trial);
  EXPECT_GT(r.lowpass_hz, 10.0);
  EXPECT_GE(r.lowpass_scores.size(), 5u);
  EXPECT_LT(cm(r.r1 - s.r1), kTolCm);
  EXPECT_LT(cm(r.r2 - s.r2), kTolCm);
  JointCenterOptions fixed10;
  fixed10.lowpass_hz = 10.0;
  const auto r10 = estimate(s.trial, fixed10);
  EXPECT_TRUE(r10.lowpass_scores.empty());
  EXPECT_EQ(r10.lowpass_hz, 10.0);
}

// The angular acceleration's error estimate (5- minus 3-point difference):
// the 3-point stencil's leading error term -dt^2/6 w''' on a smooth signal,
// exact zero on a quadratic, and large only at a transient the sampling
// does not resolve.
TEST(Preprocess, AngularAccelerationErrorEstimate) {
  const double rate = 100.0, dt = 1.0 / rate, f = 2.0, om = 2 * kPi * f;
  const Eigen::Index n = 400;
  Eigen::Matrix3Xd w(3, n);
  for (Eigen::Index k = 0; k < n; ++k) {
    const double t = static_cast<double>(k) * dt;
    w.col(k) = Vec3(std::sin(om * t), 0.5 * t * t - t, 0.0);
  }
  const Eigen::Matrix3Xd e = angularAccelerationError(w, dt);
  for (Eigen::Index k = 2; k + 2 < n; ++k) {
    const double t = static_cast<double>(k) * dt;
    const double third = -om * om * om * std::cos(om * t);  // w'''
    EXPECT_NEAR(e(0, k), -dt * dt / 6.0 * third, 0.02 * om * om * om * dt * dt / 6.0);
    EXPECT_NEAR(e(1, k), 0.0, 1e-9);
  }
  EXPECT_EQ(e.col(0).norm(), 0.0);
  EXPECT_EQ(e.col(n - 1).norm(), 0.0);
  // A 15-ms kink (a heel strike's) between samples: the estimate rises by
  // orders of magnitude where it is and stays as it was elsewhere.
  Eigen::Matrix3Xd kink = w;
  for (Eigen::Index k = 0; k < n; ++k) {
    const double x = (static_cast<double>(k) * dt - 2.003) / 0.015;
    kink(0, k) += -x / 0.015 * 0.05 * std::exp(-0.5 * x * x);
  }
  const Eigen::Matrix3Xd ek = angularAccelerationError(kink, dt);
  EXPECT_GT(ek.row(0).segment(195, 10).cwiseAbs().maxCoeff(),
            100.0 * e.row(0).cwiseAbs().maxCoeff());
  EXPECT_NEAR(ek(0, 300), e(0, 300), 1e-9);
}

// How much gyro noise reaches the angular acceleration: without a low-pass
// the 5-point stencil's sqrt(130) / 12 per dt; with one, what white noise
// through the same steps shows.
TEST(Preprocess, AngularAccelerationNoiseGain) {
  const double rate = 100.0, dt = 1.0 / rate;
  EXPECT_NEAR(angularAccelerationNoiseGain(0.0, rate), std::sqrt(130.0) / 12.0 / dt, 1e-9);
  std::mt19937_64 rng(5);
  std::normal_distribution<double> N(0.0, 1.0);
  Eigen::Matrix3Xd w(3, 200000);
  for (Eigen::Index k = 0; k < w.cols(); ++k) w.col(k) = Vec3(N(rng), N(rng), N(rng));
  for (double fc : {5.0, 10.0, 20.0}) {
    const Eigen::Matrix3Xd dw = angularAcceleration(lowpassZeroPhase(w, fc, rate), dt);
    const double measured = std::sqrt(dw.middleCols(100, w.cols() - 200).squaredNorm() /
                                      (3.0 * static_cast<double>(w.cols() - 200)));
    const double gain = angularAccelerationNoiseGain(fc, rate);
    EXPECT_NEAR(measured, gain, 0.01 * gain) << fc << " Hz";
    EXPECT_LT(gain, angularAccelerationNoiseGain(0.0, rate));
  }
}

// The spectral rule for the link's angular acceleration: the cut-off sits
// above the signal band (2.5 x its edge), none for broadband signals, and
// the floor comes from the still start's noise.
TEST(Preprocess, LowpassRuleFollowsTheSpectrum) {
  const double rate = 100.0;
  const Eigen::Index n = 6000;
  std::mt19937 rng(5);
  std::normal_distribution<double> N(0.0, 0.003);
  Eigen::Matrix3Xd slow(3, n), broad(3, n);
  for (Eigen::Index k = 0; k < n; ++k) {
    const double t = static_cast<double>(k) / rate;
    const double s = std::sin(2 * kPi * 1.5 * t) + 0.3 * std::sin(2 * kPi * 3.0 * t);
    slow.col(k) = Vec3(s + N(rng), 0.5 * s + N(rng), N(rng));
    double b = 0.0;  // harmonics up to 45 Hz
    for (int h = 1; h <= 30; ++h) b += 0.2 * std::sin(2 * kPi * 1.5 * h * t + h);
    broad.col(k) = Vec3(b + N(rng), N(rng), N(rng));
  }
  const Vec3 noise = Vec3::Constant(0.003);
  const LowpassChoice a = chooseLowpass(slow, rate, noise, 0);
  // The 3 Hz line's window leakage lifts a few bins above it over 10x the
  // (very low) floor: the edge errs on the high side, as intended.
  EXPECT_GE(a.band_edge_hz, 2.9);
  EXPECT_LE(a.band_edge_hz, 5.0);
  EXPECT_NEAR(a.cutoff_hz, 2.5 * a.band_edge_hz, 1e-9);
  EXPECT_NEAR(a.noise_floor, 2.0 * 3 * 0.003 * 0.003 / rate, 1e-12);
  const LowpassChoice b = chooseLowpass(broad, rate, noise, 0);
  EXPECT_EQ(b.cutoff_hz, 0.0) << b.rule;
  DerivativeOptions off;
  off.lowpass_hz = 0.0;
  EXPECT_EQ(chooseLowpass(slow, rate, noise, 0, off).cutoff_hz, 0.0);
  DerivativeOptions given;
  given.lowpass_hz = 12.0;
  EXPECT_EQ(chooseLowpass(slow, rate, noise, 0, given).cutoff_hz, 12.0);
}

// Recorded 3-D sets: within 2 cm of the set-up's measured vectors. The
// sample copy of 3D_01 is always there; the others when ../shared is.
TEST(JointCenterRecorded, ThreeDofSetsAgreeWithin2cm) {
  std::vector<std::string> sets = {test::sourcePath("sample_data/dfjimu/3D_01")};
  const std::string shared = test::sourcePath("../shared/data/dfjimu");
  for (const char* n : {"3D_02", "3D_03", "3D_04", "3D_05"}) {
    if (std::filesystem::exists(shared + "/" + n + ".csv")) sets.push_back(shared + "/" + n);
  }
  for (const auto& base : sets) {
    const ImuTrial tr = readTrialCsv(base + ".csv");
    const auto meta = json::parseFile(base + ".json");
    const auto r = estimate(tr);
    EXPECT_LT(cm(r.r1 - meta.at("r1").get<Vec3>()), kTolRecordedCm) << base;
    EXPECT_LT(cm(r.r2 - meta.at("r2").get<Vec3>()), kTolRecordedCm) << base;
    EXPECT_FALSE(r.hinge) << base;
  }
}

TEST(JointCenterCli, PrintsJsonAndFailsWithExit1OnStillData) {
  const auto r = test::runJointkin("-q joint-center '" +
                                   test::sourcePath("sample_data/dfjimu/3D_01.csv") + "'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = json::parse(r.out);
  EXPECT_EQ(j.at("r1").size(), 3u);
  EXPECT_TRUE(j.at("conditioning").at("condition_number").is_number());
  EXPECT_GT(j.at("samples_used").get<double>(), 500);

  test::TempDir d;
  std::string s =
      "t,acc1_x,acc1_y,acc1_z,gyr1_x,gyr1_y,gyr1_z,acc2_x,acc2_y,acc2_z,gyr2_x,gyr2_y,gyr2_z\n";
  for (int k = 0; k < 2000; ++k) s += std::to_string(k * 0.01) + ",0,0,9.81,0,0,0,0,0,9.81,0,0,0\n";
  test::writeText(d.file("still.csv"), s);
  const auto f = test::runJointkin("joint-center '" + d.file("still.csv") + "'");
  EXPECT_EQ(f.exit_code, 1);
  EXPECT_NE(f.err.find("not enough excitation"), std::string::npos) << f.err;
  EXPECT_TRUE(f.out.empty());
}

}  // namespace
}  // namespace jointkin
