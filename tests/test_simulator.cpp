#include <algorithm>
#include <cmath>

#include "jointkin/io/json_file.hpp"
#include "jointkin/io/trial_csv.hpp"
#include "jointkin/model/integrate.hpp"
#include "jointkin/model/joint_center_accel.hpp"
#include "jointkin/model/preprocess.hpp"
#include "jointkin/simulate/motion.hpp"
#include "jointkin/simulate/rotation_chain.hpp"
#include "jointkin/simulate/simulator.hpp"
#include "test_util.hpp"

namespace jointkin {
namespace {

using sim::Jet2;

sim::SimulationOptions opts(const std::string& motion, double duration, double rate,
                            const std::string& grade = "ideal", unsigned long long seed = 1) {
  return test::simOptions(motion, duration, grade, seed, rate);
}

TEST(Jet, ProductAndChainRules) {
  const double t = 0.7, h = 1e-4;
  auto f = [](Jet2 x) { return sin(2.0 * x) * x * x + cos(x * x); };
  auto fv = [&](double x) { return f(Jet2(x)).v; };
  const Jet2 j = f(Jet2::time(t));
  EXPECT_NEAR(j.d, (fv(t + h) - fv(t - h)) / (2 * h), 1e-7);
  EXPECT_NEAR(j.dd, (fv(t + h) - 2 * fv(t) + fv(t - h)) / (h * h), 1e-5);
}

TEST(Jet, SmoothstepIsC2) {
  const double eps = 1e-9;
  for (double x : {0.0, 1.0}) {
    const Jet2 a = sim::smoothstep(Jet2::time(x - eps)), b = sim::smoothstep(Jet2::time(x + eps));
    EXPECT_NEAR(a.v, b.v, 1e-8);
    EXPECT_NEAR(a.d, b.d, 1e-6);
    EXPECT_NEAR(a.dd, b.dd, 1e-6);
  }
  const Jet2 i = sim::smoothstepIntegral(Jet2::time(1.0 + eps));
  EXPECT_NEAR(i.v, 0.5, 1e-8);
  EXPECT_NEAR(i.d, 1.0, 1e-8);
}

// The chain's analytic rate and acceleration match finite differences of
// its rotation matrix: R^T dR/dt = [w x].
TEST(RotationChain, RateAndAccelerationMatchFiniteDifferences) {
  auto chainAt = [](double tv) {
    const Jet2 t = Jet2::time(tv);
    return sim::evalChain({{Vec3::UnitZ(), 0.8 * sin(1.3 * t)},
                           {Vec3::UnitY(), 0.5 * cos(2.1 * t) + 0.2 * t},
                           {Vec3(1, 1, 0).normalized(), 0.7 * sin(0.9 * t * t)}});
  };
  const double t = 1.1, h = 1e-5;
  const auto k = chainAt(t);
  const Mat3 dR = (chainAt(t + h).R - chainAt(t - h).R) / (2 * h);
  const Mat3 W = k.R.transpose() * dR;
  EXPECT_LT((Vec3(W(2, 1), W(0, 2), W(1, 0)) - k.w).norm(), 1e-7);
  const Vec3 dw_fd = (chainAt(t + h).w - chainAt(t - h).w) / (2 * h);
  EXPECT_LT((dw_fd - k.dw).norm(), 1e-6);
}

class SimulatorMotions : public ::testing::TestWithParam<std::string> {};

// Integrating noise-free gyro data reproduces the true orientations. At
// 1 kHz the integrator's own error is negligible, so what remains is the
// consistency of the simulated rates with the simulated orientations.
TEST_P(SimulatorMotions, NoiseFreeGyroIntegratesToTruth) {
  const auto s = sim::simulate(opts(GetParam(), 60.0, 1000.0));
  const auto q1 = integrateGyro(s.trial.gyr1, s.trial.dt(), s.q_GS1.front());
  const auto q2 = integrateGyro(s.trial.gyr2, s.trial.dt(), s.q_GS2.front());
  double worst = 0.0;
  for (std::size_t k = 0; k < q1.size(); k += 100) {
    worst = std::max({worst, test::angleDeg(q1[k], s.q_GS1[k]), test::angleDeg(q2[k], s.q_GS2[k])});
  }
  // Jogging's heel-strike transients (8-15 ms, up to 10 rad/s) leave the
  // 1 kHz integrator a little more.
  const double tol = GetParam() == "jog" ? 0.02 : 0.01;
  EXPECT_LE(worst, tol);
  EXPECT_LE(test::angleDeg(q1.back(), s.q_GS1.back()), tol);
  EXPECT_LE(test::angleDeg(q2.back(), s.q_GS2.back()), tol);
}

// Paper eq. 4 with a_jc from eq. 5 (our sign): R_GS1 a_jc,1 = R_GS2 a_jc,2.
double linkResidualRms(const sim::Simulation& s) {
  const double dt = s.trial.dt();
  const auto dw1 = angularAcceleration(s.trial.gyr1, dt);
  const auto dw2 = angularAcceleration(s.trial.gyr2, dt);
  const auto a1 = jointCenterAccel(s.trial.acc1, s.trial.gyr1, dw1, s.r1);
  const auto a2 = jointCenterAccel(s.trial.acc2, s.trial.gyr2, dw2, s.r2);
  double sum = 0.0;
  std::size_t n = 0;
  for (Eigen::Index k = 2; k + 2 < a1.cols(); ++k) {
    const auto i = static_cast<std::size_t>(k);
    sum += (s.q_GS1[i] * Vec3(a1.col(k)) - s.q_GS2[i] * Vec3(a2.col(k))).squaredNorm();
    ++n;
  }
  return std::sqrt(sum / static_cast<double>(n));
}

TEST_P(SimulatorMotions, LinkEquationHoldsWithTruth) {
  // Noise-free at 1 kHz: only the 5-point difference's truncation error
  // remains (at 100 Hz the heel-strike transients of jogging leave 0.04).
  EXPECT_LT(linkResidualRms(sim::simulate(opts(GetParam(), 30.0, 1000.0))), 0.01);
  // With sensor noise and biases: the noise level (acc noise, gyro noise
  // through K r, the biases), well below the motion's accelerations.
  const auto noisy = sim::simulate(opts(GetParam(), 30.0, 100.0, "good"));
  EXPECT_LT(linkResidualRms(noisy), 0.25);
  EXPECT_GT(linkResidualRms(noisy), 0.02);
}

TEST_P(SimulatorMotions, StillSensorReadsGravityUp) {
  const auto s = sim::simulate(opts(GetParam(), 10.0, 100.0));
  for (Eigen::Index k : {0, 100, 400}) {  // inside the 5 s still start
    const auto i = static_cast<std::size_t>(k);
    const Vec3 up1 = s.q_GS1[i] * Vec3(s.trial.acc1.col(k));
    const Vec3 up2 = s.q_GS2[i] * Vec3(s.trial.acc2.col(k));
    EXPECT_LT((up1 - Vec3(0, 0, sim::kGravity)).norm(), 1e-9);
    EXPECT_LT((up2 - Vec3(0, 0, sim::kGravity)).norm(), 1e-9);
    EXPECT_LT(s.trial.gyr1.col(k).norm(), 1e-12);
  }
  // And it moves afterwards.
  double peak = 0.0;
  for (Eigen::Index k = 600; k < s.trial.gyr1.cols(); ++k)
    peak = std::max(peak, s.trial.gyr1.col(k).norm());
  EXPECT_GT(peak, 0.5);
}

TEST_P(SimulatorMotions, LeverArmsAreRealistic) {
  for (unsigned long long seed : {1ULL, 2ULL, 3ULL}) {
    const auto s = sim::simulate(opts(GetParam(), 6.0, 100.0, "ideal", seed));
    EXPECT_GT(s.r1.norm(), 0.08);
    EXPECT_LT(s.r1.norm(), 0.35);
    EXPECT_GT(s.r2.norm(), 0.08);
    EXPECT_LT(s.r2.norm(), 0.35);
  }
}

TEST_P(SimulatorMotions, ReferenceCarriesTheMisalignments) {
  const auto s = sim::simulate(opts(GetParam(), 8.0, 100.0));
  for (std::size_t k : {0u, 300u, 799u}) {
    // q_R1R2 = q_R1S1 q_S1S2 q_S2R2 (paper eq. 11), whatever q_BG is.
    const Quat q_R1R2 = s.q_BR1[k].conjugate() * s.q_BR2[k];
    const Quat expect = s.q_S1R1.conjugate() * s.q_S1S2(k) * s.q_S2R2;
    // (An angle near 0 from the quaternion's scalar part resolves about
    // 1e-6 deg: the arm's rounding showed 1.7e-6.)
    EXPECT_LT(test::angleDeg(q_R1R2, expect), 1e-5);
  }
  EXPECT_NEAR(rotationAngle(s.q_S1R1, Quat::Identity()) * kDegPerRad, 3.0, 1e-9);
}

INSTANTIATE_TEST_SUITE_P(AllMotions, SimulatorMotions,
                         ::testing::Values("gait", "jog", "chair", "cycling", "robot", "arm",
                                           "pendulum", "arbitrary"));

// --vary: the set-up is drawn per seed within the documented ranges, and the
// physics stays consistent (the link holds with the truth, noise-free).
TEST(Simulator, VaryDrawsTheSetUpWithinItsRanges) {
  std::vector<double> lengths;
  for (unsigned long long seed = 1; seed <= 8; ++seed) {
    auto o = opts("gait", 20.0, 100.0, "consumer", seed);
    o.vary = true;
    const auto s = sim::simulate(o);
    for (const Vec3* r : {&s.r1, &s.r2}) {
      EXPECT_GE(r->norm(), 0.05 - 1e-9);
      EXPECT_LE(r->norm(), 0.30 + 1e-9);
      lengths.push_back(r->norm());
    }
    EXPECT_LE(s.acc_bias1.cwiseAbs().maxCoeff(), 0.3);
    EXPECT_LE(s.gyr_bias2_start.cwiseAbs().maxCoeff(), 3.0 * kRadPerDeg);
  }
  const auto [lo, hi] = std::minmax_element(lengths.begin(), lengths.end());
  EXPECT_GT(*hi - *lo, 0.08) << "lengths are drawn, not fixed";
  auto o = opts("gait", 30.0, 1000.0, "ideal", 5);
  o.vary = true;
  EXPECT_LT(linkResidualRms(sim::simulate(o)), 0.01);
}

// Heel-strike impacts (vary) put content above 10 Hz into the shank's rates;
// the fixed gait has none there.
TEST(Simulator, VariedGaitHasContentAbove10Hz) {
  auto o = opts("gait", 60.0, 200.0, "ideal", 3);
  const auto fixed = sim::simulate(o);
  o.vary = true;
  const auto varied = sim::simulate(o);
  auto highBand = [](const sim::Simulation& s) {
    // RMS of the rates minus their 10 Hz low-pass: what lies above 10 Hz.
    const Eigen::Matrix3Xd lp = lowpassZeroPhase(s.trial.gyr2, 10.0, s.trial.rate_hz);
    return std::sqrt((s.trial.gyr2 - lp).squaredNorm() / static_cast<double>(lp.cols()));
  };
  EXPECT_GT(highBand(varied), 10.0 * highBand(fixed));
}

// Chair rises: long still sitting at about 90 deg of knee flexion.
TEST(Simulator, ChairRisesSitAtNinetyDegrees) {
  const auto s = sim::simulate(opts("chair", 40.0, 100.0, "ideal", 2));
  EXPECT_LT(rotationAngle(s.q_S1S2(300), s.q_S1S2(0)) * kDegPerRad, 1.0);  // both seated
  // The knee (segment frames, no mounting): about 92 deg seated, straight standing.
  sim::MotionParams mp;
  mp.duration_s = 40.0;
  const auto m = sim::makeMotion("chair", mp);
  auto knee = [&](double t) {
    const auto st = m->at(t);
    return Eigen::AngleAxisd(st.seg1.R.transpose() * st.seg2.R).angle() * kDegPerRad;
  };
  EXPECT_NEAR(knee(1.0), 92.0, 3.0);
  double straightest = 180.0;
  for (double t = 5.0; t < 14.0; t += 0.1) straightest = std::min(straightest, knee(t));
  EXPECT_LT(straightest, 10.0);
  const auto periods = findStillPeriods(s.trial);
  EXPECT_GE(periods.size(), 2u) << "still again between the rises";
}

TEST(Simulator, SameSeedSameDataOtherSeedOtherData) {
  const auto a = sim::simulate(opts("gait", 10.0, 100.0, "good", 7));
  const auto b = sim::simulate(opts("gait", 10.0, 100.0, "good", 7));
  const auto c = sim::simulate(opts("gait", 10.0, 100.0, "good", 8));
  EXPECT_EQ(a.trial.acc1, b.trial.acc1);
  EXPECT_NE(a.trial.acc1, c.trial.acc1);
}

TEST(Simulator, NoiseLevelsMatchTheGrade) {
  const auto s = sim::simulate(opts("gait", 10.0, 100.0, "consumer"));
  const auto still = initialStill(s.trial, 4.0);
  ASSERT_TRUE(still.has_value());
  for (int a = 0; a < 3; ++a) {
    EXPECT_NEAR(still->s1.gyr_noise_std[a], 0.01, 0.002);
    EXPECT_NEAR(still->s2.acc_noise_std[a], 0.08, 0.015);
    EXPECT_NEAR(std::abs(still->s1.gyr_bias[a]), 1.5 * kRadPerDeg, 0.003);
  }
}

// The still start's bias and its standard error: std / sqrt(n) for white
// noise; sway (slow rotation that the mean takes for bias) raises it through
// the batch means.
TEST(Simulator, StillStartBiasHasItsStandardError) {
  auto s = sim::simulate(opts("gait", 10.0, 100.0, "good"));
  auto still = initialStill(s.trial, 4.0);
  ASSERT_TRUE(still.has_value());
  const double white = 0.003 / std::sqrt(400.0);
  for (int a = 0; a < 3; ++a) {
    EXPECT_GE(still->s1.gyr_bias_se[a], 0.8 * white);
    EXPECT_LT(still->s1.gyr_bias_se[a], 2.5 * white);
  }
  for (std::size_t k = 0; k < 400; ++k) {
    s.trial.gyr1(0, static_cast<Eigen::Index>(k)) += 0.01 * std::sin(2.0 * kPi * 0.2 * s.trial.t[k]);
  }
  still = initialStill(s.trial, 4.0);
  ASSERT_TRUE(still.has_value());
  EXPECT_GT(still->s1.gyr_bias_se[0], 5.0 * white);
  const PreparedTrial prep = prepareTrial(s.trial, still);
  EXPECT_DOUBLE_EQ(prep.gyr_bias_sigma1, still->s1.gyr_bias_se.maxCoeff());
}

TEST(Simulator, GaitHasPausesAndTurns) {
  const auto s = sim::simulate(opts("gait", 180.0, 50.0, "good", 3));
  const auto periods = findStillPeriods(s.trial);
  const auto later = std::count_if(periods.begin(), periods.end(),
                                   [](const StillPeriod& p) { return p.t_begin > 10.0; });
  EXPECT_GE(later, 1) << "a standing pause after the start";
  // Heading of the thigh's sensor, seen through q_GS1 * x, turns by more than
  // 90 degrees over the trial.
  double min_dot = 1.0;
  const Vec3 x0 = s.q_GS1[300] * Vec3::UnitX();
  for (std::size_t k = 300; k < s.q_GS1.size(); k += 50) {
    Vec3 x = s.q_GS1[k] * Vec3::UnitX();
    x.z() = 0;
    Vec3 x0h = x0;
    x0h.z() = 0;
    min_dot = std::min(min_dot, x.normalized().dot(x0h.normalized()));
  }
  EXPECT_LT(min_dot, 0.0);
}

TEST(Simulator, RobotSpeedFactorScalesRates) {
  auto peak = [](const sim::Simulation& s) {
    double p = 0.0;
    for (Eigen::Index k = 0; k < s.trial.gyr1.cols(); ++k)
      p = std::max(p, s.trial.gyr1.col(k).norm());
    return p;
  };
  auto o = opts("robot", 40.0, 100.0);
  const double full = peak(sim::simulate(o));
  o.speed = 0.5;
  const double half = peak(sim::simulate(o));
  EXPECT_NEAR(half / full, 0.5, 0.05);
}

TEST(Simulator, WritesAllFilesReadableByTheTrialReader) {
  test::TempDir d;
  auto o = opts("arbitrary", 5.0, 100.0, "good");
  o.static_s = 1.0;
  const auto s = sim::simulate(o);
  sim::writeSimulation(s, d.file("x"));
  const ImuTrial tr = readTrialCsv(d.file("x.csv"));
  ASSERT_EQ(tr.size(), s.trial.size());
  EXPECT_NEAR(tr.acc2(1, 123), s.trial.acc2(1, 123), 1e-8);
  const auto meta = json::parseFile(d.file("x.json"));
  EXPECT_LT((meta.at("r1").get<Vec3>() - s.r1).norm(), 1e-15);
  EXPECT_EQ(meta.at("samples").get<double>(), 500);
  EXPECT_TRUE(test::fs::exists(d.file("x_ref.csv")));
  const std::string truth = test::readText(d.file("x_truth.csv"));
  EXPECT_EQ(truth.substr(0, truth.find('\n')), "t,q_w,q_x,q_y,q_z,flexion_deg,adduction_deg,rotation_deg");
}

}  // namespace
}  // namespace jointkin
