// The smoother (Opt.-algorithm 2) and the filter (Filt.-algorithm 1): their
// residuals' Jacobians, accuracy against simulated truth, recorded-data
// regression, robustness and the CLI contract.
#include <ceres/gradient_checker.h>
#include <ceres/manifold.h>

#include <array>
#include <random>

#include "jointkin/error.hpp"
#include "jointkin/estimation/pipeline.hpp"
#include "jointkin/estimation/stream_filter.hpp"
#include "jointkin/estimation/smoother_residuals.hpp"
#include "jointkin/io/angles_csv.hpp"
#include "jointkin/io/json_file.hpp"
#include "jointkin/io/trial_csv.hpp"
#include "jointkin/math/so3.hpp"
#include "jointkin/simulate/simulator.hpp"
#include "test_util.hpp"

namespace jointkin {
namespace {

/// The options of a randomised simulation (simulate --vary) of one motion.
sim::SimulationOptions variedOptions(const std::string& motion, double duration_s,
                                     const std::string& grade, unsigned seed, double rate_hz = 100.0) {
  sim::SimulationOptions o = test::simOptions(motion, duration_s, grade, seed, rate_hz);
  o.vary = true;
  return o;
}

/// A randomised simulation (simulate --vary) of one motion.
sim::Simulation variedSimulation(const std::string& motion, double duration_s,
                                 const std::string& grade, unsigned seed, double rate_hz = 100.0) {
  return sim::simulate(variedOptions(motion, duration_s, grade, seed, rate_hz));
}

/// RMS angle between estimated and true q_S1S2 from sample k0 on [deg].
double rmsFrom(const std::vector<Quat>& q, const sim::Simulation& s, std::size_t k0) {
  double sum = 0.0;
  for (std::size_t k = k0; k < q.size(); ++k) sum += std::pow(test::angleDeg(q[k], s.q_S1S2(k)), 2);
  return std::sqrt(sum / static_cast<double>(q.size() - k0));
}

constexpr double kTolJacobian = 1e-6;  // relative, against numeric differentiation

Quat randomQuat(std::mt19937& rng) {
  std::normal_distribution<double> N(0.0, 1.0);
  return Quat(N(rng), N(rng), N(rng), N(rng)).normalized();
}

TEST(So3, JacobiansMatchDefinitions) {
  std::mt19937 rng(1);
  const Vec3 phi(0.3, -0.7, 0.4), d(1e-7, -2e-7, 1.5e-7);
  // Exp(phi + d) = Exp(phi) Exp(Jr(phi) d)
  const Quat lhs = quatExp(phi + d), rhs = quatExp(phi) * quatExp(rightJacobian(phi) * d);
  EXPECT_LT(rotationAngle(lhs, rhs), 1e-12);
  EXPECT_LT((rightJacobian(phi) * rightJacobianInverse(phi) - Mat3::Identity()).norm(), 1e-12);
  // The Plus Jacobian matches Ceres' QuaternionManifold.
  const Quat q = randomQuat(rng);
  double x[4], J[12];
  quatToWxyz(q, x);
  ceres::QuaternionManifold().PlusJacobian(x, J);
  const Eigen::Map<Eigen::Matrix<double, 4, 3, Eigen::RowMajor>> Jc(J);
  EXPECT_LT((Jc - quaternionPlusJacobian(q)).norm(), 1e-12);
}

/// Compares the analytic Jacobians of `cost` (in the manifolds' tangent
/// spaces) with Ceres' numeric ones, element-wise against the block's scale
/// (entries that are exactly zero analytically come out ~1e-14 numerically,
/// so a per-entry relative error is meaningless there).
::testing::AssertionResult jacobiansMatch(const ceres::CostFunction& cost,
                                          const std::vector<const ceres::Manifold*>& manifolds,
                                          const double* const* params) {
  ceres::NumericDiffOptions nd;
  ceres::GradientChecker checker(&cost, &manifolds, nd);
  ceres::GradientChecker::ProbeResults out;
  checker.Probe(params, kTolJacobian, &out);
  if (!out.return_value) return ::testing::AssertionFailure() << "cost function failed";
  for (std::size_t b = 0; b < out.local_jacobians.size(); ++b) {
    const auto& J = out.local_jacobians[b];
    const auto& N = out.local_numeric_jacobians[b];
    const double scale = std::max(1.0, N.cwiseAbs().maxCoeff());
    const double err = (J - N).cwiseAbs().maxCoeff();
    if (err > kTolJacobian * scale) {
      return ::testing::AssertionFailure()
             << "block " << b << ": max error " << err << " against scale " << scale << "\n"
             << out.error_log;
    }
  }
  return ::testing::AssertionSuccess();
}

// Every hand-written Jacobian against numeric differentiation on the
// quaternion manifold.
TEST(SmootherResiduals, JacobiansMatchNumericDifferentiation) {
  std::mt19937 rng(7);
  ceres::QuaternionManifold qm;
  for (int trial = 0; trial < 5; ++trial) {
    double q1[4], q2[4], db[3] = {0.01, -0.02, 0.005};
    quatToWxyz(randomQuat(rng), q1);
    const Quat step = quatExp(Vec3(0.02, -0.01, 0.03));
    quatToWxyz(quatFromWxyz(q1) * step * quatExp(Vec3(1e-3, 2e-3, -1e-3)), q2);

    const LinkCost link(Vec3(1.0, 9.5, -2.0), Vec3(-0.5, 8.8, 3.0), 10.0);
    const std::vector<const ceres::Manifold*> m2 = {&qm, &qm};
    const double* p2[2] = {q1, q2};
    EXPECT_TRUE(jacobiansMatch(link, m2, p2));

    const DynamicsCost dyn(Vec3(0.02, -0.01, 0.03), 0.01, 300.0);
    const std::vector<const ceres::Manifold*> m3 = {&qm, &qm, nullptr};
    const double* p3[3] = {q1, q2, db};
    EXPECT_TRUE(jacobiansMatch(dyn, m3, p3));

    // 1 rad from q1: away from Log's branch cut at pi.
    const OrientationPriorCost prior(quatExp(Vec3(0.5, -0.3, 0.8)) * quatFromWxyz(q1), 1e3);
    const std::vector<const ceres::Manifold*> m1 = {&qm};
    const double* p1[1] = {q1};
    EXPECT_TRUE(jacobiansMatch(prior, m1, p1));

    const RandomWalkStep walk(1e-3);
    const double b0[3] = {0.001, 0.0, -0.002};
    const double* pb[2] = {b0, db};
    EXPECT_TRUE(jacobiansMatch(walk, {nullptr, nullptr}, pb));

    // The link with the calibration blocks r = [r1; r2], b1, b2.
    const Mat3 K1 = leverMatrix(Vec3(1.0, -2.0, 0.5), Vec3(10.0, 3.0, -7.0));
    const Mat3 K2 = leverMatrix(Vec3(-0.5, 1.5, 2.0), Vec3(-4.0, 8.0, 2.0));
    const CalibratedLinkCost clink(Vec3(1.0, 9.5, -2.0), K1, Vec3(-0.5, 8.8, 3.0), K2, 10.0);
    const double r[6] = {0.1, -0.05, 0.2, -0.12, 0.03, -0.15};
    const double ba[3] = {0.02, -0.01, 0.03}, bb[3] = {0.0, 0.04, -0.02};
    const std::vector<const ceres::Manifold*> mc = {&qm, &qm, nullptr, nullptr, nullptr};
    const double* pc[5] = {q1, q2, r, ba, bb};
    EXPECT_TRUE(jacobiansMatch(clink, mc, pc));

    // And with the two accelerometer lags [s] as blocks 5 and 6.
    const LaggedLinkCost llink(Vec3(1.0, 9.5, -2.0), Vec3(3.0, -8.0, 5.0), K1, Vec3(-0.5, 8.8, 3.0),
                               Vec3(-6.0, 2.0, 9.0), K2, 10.0);
    const double L1[1] = {0.012}, L2[1] = {-0.004};
    const std::vector<const ceres::Manifold*> ml = {&qm, &qm, nullptr, nullptr, nullptr, nullptr, nullptr};
    const double* pl[7] = {q1, q2, r, ba, bb, L1, L2};
    EXPECT_TRUE(jacobiansMatch(llink, ml, pl));
    // At zero lags it is the calibrated link.
    const double zero[1] = {0.0};
    const double* pz[7] = {q1, q2, r, ba, bb, zero, zero};
    double el[3], ec[3];
    ASSERT_TRUE(llink.Evaluate(pz, el, nullptr));
    ASSERT_TRUE(clink.Evaluate(pc, ec, nullptr));
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(el[i], ec[i], 1e-12);
  }
}

// The link and dynamics residuals are taken in a sensor's frame: a common
// rotation of all orientations (the free global frame) leaves them
// unchanged, and their norms are the G-frame residuals' (the cost is the
// paper's eq. 8 either way).
TEST(SmootherResiduals, InvariantToTheCommonRotation) {
  std::mt19937 rng(7);
  for (int trial = 0; trial < 5; ++trial) {
    const Quat q1 = randomQuat(rng), q2 = randomQuat(rng), C = randomQuat(rng);
    const Quat q1n = q1 * quatExp(Vec3(0.02, -0.01, 0.03)) * quatExp(Vec3(1e-3, 2e-3, -1e-3));
    const Vec3 a1(1.0, 9.5, -2.0), a2(-0.5, 8.8, 3.0), phi(0.02, -0.01, 0.03);
    const double db[3] = {0.01, -0.02, 0.005};
    auto eval = [](const ceres::CostFunction& f, std::vector<Quat> qs, const double* extra) {
      std::vector<std::array<double, 4>> w(qs.size());
      std::vector<const double*> p;
      for (std::size_t i = 0; i < qs.size(); ++i) {
        quatToWxyz(qs[i], w[i].data());
        p.push_back(w[i].data());
      }
      if (extra) p.push_back(extra);
      Vec3 e;
      EXPECT_TRUE(f.Evaluate(p.data(), e.data(), nullptr));
      return e;
    };
    const LinkCost link(a1, a2, 10.0);
    const Vec3 e = eval(link, {q1, q2}, nullptr);
    EXPECT_LT((eval(link, {C * q1, C * q2}, nullptr) - e).norm(), 1e-12);
    EXPECT_NEAR(e.norm(), 10.0 * linkResidual(q1.toRotationMatrix(), a1, q2.toRotationMatrix(), a2).norm(),
                1e-10);
    const DynamicsCost dyn(phi, 0.01, 300.0);
    const Vec3 d = eval(dyn, {q1, q1n}, db);
    EXPECT_LT((eval(dyn, {C * q1, C * q1n}, db) - d).norm(), 1e-9);
    const Vec3 phi_b = phi - 0.01 * Eigen::Map<const Vec3>(db);
    EXPECT_NEAR(d.norm(), 300.0 * dynamicsResidual(q1, q1n, quatExp(phi_b)).norm(), 1e-9);
  }
}

// The calibrated link at c equals the plain link at a_jc = y - b + K r.
TEST(SmootherResiduals, CalibratedLinkIsThePlainLinkAtTheCalibration) {
  std::mt19937 rng(3);
  double q1[4], q2[4];
  quatToWxyz(randomQuat(rng), q1);
  quatToWxyz(randomQuat(rng), q2);
  const Vec3 y1(0.5, 9.7, -1.0), y2(-1.0, 9.0, 2.0), w1(1, 2, 3), dw1(-3, 1, 4), w2(-1, 0.5, 2),
      dw2(2, -5, 1);
  LinkCalibration cal;
  cal.r1 = Vec3(0.1, 0.02, -0.2);
  cal.r2 = Vec3(-0.05, 0.1, 0.15);
  cal.b1 = Vec3(0.03, -0.02, 0.01);
  cal.b2 = Vec3(-0.01, 0.05, 0.0);
  const Mat3 K1 = leverMatrix(w1, dw1), K2 = leverMatrix(w2, dw2);
  const auto c = cal.stacked();
  const CalibratedLinkCost clink(y1, K1, y2, K2, 5.0);
  const LinkCost link(y1 - cal.b1 + K1 * cal.r1, y2 - cal.b2 + K2 * cal.r2, 5.0);
  double e1[3], e2[3];
  const double* pc[5] = {q1, q2, c.data(), c.data() + 6, c.data() + 9};
  const double* pl[2] = {q1, q2};
  ASSERT_TRUE(clink.Evaluate(pc, e1, nullptr));
  ASSERT_TRUE(link.Evaluate(pl, e2, nullptr));
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(e1[i], e2[i], 1e-12);
  // And K r as the lever term.
  EXPECT_LT((K1 * cal.r1 - leverTerm(w1, dw1, cal.r1)).norm(), 1e-12);
}

struct SimRun {
  sim::Simulation sim;
  PipelineResult res;
};

SimRun runOnSimulation(const std::string& motion, double duration, const std::string& grade,
                       const std::string& method, unsigned long long seed, double speed = 1.0) {
  sim::SimulationOptions o = test::simOptions(motion, duration, grade, seed);
  o.speed = speed;
  SimRun r{sim::simulate(o), {}};
  const TrialCheck check = checkTrial(r.sim.trial);
  PipelineOptions p;
  p.method = method;
  r.res = estimateJointAngles(r.sim.trial, check, p);
  return r;
}

struct ErrorStats {
  double rms = 0, max = 0, first_minute = 0, last_minute = 0;
};

/// Angle between estimate and truth from `start_s` on [deg].
ErrorStats errors(const SimRun& r, double start_s) {
  const auto q = r.res.relative();
  const double rate = r.sim.trial.rate_hz;
  const auto k0 = static_cast<std::size_t>(start_s * rate);
  const auto minute = static_cast<std::size_t>(60 * rate);
  ErrorStats e;
  double s = 0, sf = 0, sl = 0;
  std::size_t nf = 0, nl = 0;
  const std::size_t n = q.size();
  for (std::size_t k = k0; k < n; ++k) {
    const double a = test::angleDeg(q[k], r.sim.q_S1S2(k));
    s += a * a;
    e.max = std::max(e.max, a);
    if (k < k0 + minute) sf += a * a, ++nf;
    if (k + minute >= n) sl += a * a, ++nl;
  }
  e.rms = std::sqrt(s / static_cast<double>(n - k0));
  e.first_minute = std::sqrt(sf / static_cast<double>(nf));
  e.last_minute = std::sqrt(sl / static_cast<double>(nl));
  return e;
}

// Issue targets: 7-minute gait, grade good: RMS <= 0.3, max <= 1.5, no growth.
TEST(Smoother, SevenMinuteGaitGoodGrade) {
  const auto r = runOnSimulation("gait", 420, "good", "smooth", 21);
  const auto e = errors(r, r.sim.options.static_s);
  EXPECT_LE(e.rms, 0.3);
  EXPECT_LE(e.max, 1.5);
  EXPECT_LE(e.last_minute, e.first_minute + 0.2);
  ASSERT_TRUE(r.res.smoother.has_value());
  EXPECT_TRUE(r.res.smoother->converged) << r.res.smoother->message;
}

TEST(Smoother, SevenMinuteGaitConsumerGrade) {
  const auto r = runOnSimulation("gait", 420, "consumer", "smooth", 22);
  EXPECT_LE(errors(r, r.sim.options.static_s).rms, 1.0);
}

TEST(Smoother, SlowRobotHalfSpeed) {
  const auto r = runOnSimulation("robot", 300, "good", "smooth", 23, 0.5);
  EXPECT_LE(errors(r, r.sim.options.static_s).rms, 1.0);
}

// Robustness: a gyro bias the still start gets wrong (the still start is
// cut to 0.3 s, so the estimate is poor) plus standing pauses and turns:
// the smoother must not break down anywhere.
TEST(Smoother, RobustToBiasErrorAndPauses) {
  sim::SimulationOptions o = test::simOptions("gait", 300, "consumer", 24);
  o.grade.gyr_bias = 3.0 * kRadPerDeg;
  const auto s = sim::simulate(o);
  const TrialCheck check = checkTrial(s.trial, 0.3);
  PipelineOptions p;
  const auto res = estimateJointAngles(s.trial, check, p);
  const auto q = res.relative();
  double worst = 0;
  for (std::size_t k = static_cast<std::size_t>(5 * s.trial.rate_hz); k < q.size(); ++k) {
    worst = std::max(worst, test::angleDeg(q[k], s.q_S1S2(k)));
  }
  EXPECT_LT(worst, 5.0);
}

// The default robust losses (Huber at 3 sigma_link in the smoother, Cauchy
// in the joint-centre fit): impacts that hit one sensor for single samples
// (1 % of the samples, 20 m/s^2) must change the angles little against the
// same trial without them; without a robust loss in the smoother they do.
TEST(Smoother, RobustLossesRejectImpacts) {
  const auto clean = sim::simulate(test::simOptions("gait", 180, "good", 27));
  auto hit = clean;
  std::mt19937 rng(3);
  std::uniform_int_distribution<Eigen::Index> pick(600, hit.trial.acc2.cols() - 1);
  for (int i = 0; i < 180; ++i) hit.trial.acc2.col(pick(rng)) += Vec3(15.0, -10.0, 8.0);
  auto rms = [](const sim::Simulation& s, const std::string& loss) {
    PipelineOptions p;
    p.smoother.loss = loss;
    return rmsFrom(estimateJointAngles(s.trial, checkTrial(s.trial), p).relative(), s, 600);
  };
  const double base = rms(clean, "huber"), huber = rms(hit, "huber"), none = rms(hit, "none");
  EXPECT_LT(huber, base + 0.5) << "clean " << base << ", impacts " << huber;
  EXPECT_GT(none, huber + 0.5) << "without a robust loss " << none << ", with " << huber;
}

TEST(Smoother, WindowsAgreeWithOneSolve) {
  const auto s = sim::simulate(test::simOptions("arbitrary", 150, "good", 25));
  const TrialCheck check = checkTrial(s.trial);
  PipelineOptions one, win;
  one.smoother.window_s = 0;  // one solve
  win.smoother.window_s = 40;
  win.smoother.margin_s = 15;
  const auto a = estimateJointAngles(s.trial, check, one);
  const auto b = estimateJointAngles(s.trial, check, win);
  ASSERT_GT(b.smoother->windows, 2);
  const auto qa = a.relative(), qb = b.relative();
  double worst = 0;
  for (std::size_t k = 600; k < qa.size(); ++k)
    worst = std::max(worst, test::angleDeg(qa[k], qb[k]));
  EXPECT_LT(worst, 0.1);
  // Absolute orientations are continuous across the joins.
  for (std::size_t k = 1; k < b.q_GS1.size(); ++k) {
    ASSERT_LT(test::angleDeg(b.q_GS1[k - 1], b.q_GS1[k]), 5.0) << k;
  }
}

// Issue targets, from 10 s after the first movement: 7-minute gait, grade
// good <= 0.5 deg without growth; consumer <= 2.0; slow robot <= 1.5.
TEST(Filter, SevenMinuteGaitGoodGrade) {
  const auto r = runOnSimulation("gait", 420, "good", "filter", 21);
  const auto e = errors(r, r.sim.options.static_s + 10);
  EXPECT_LE(e.rms, 0.5);
  EXPECT_LE(e.last_minute, e.first_minute + 0.2);
  EXPECT_EQ(r.res.sigma_rel.size(), r.res.q_GS1.size());
}

TEST(Filter, SevenMinuteGaitConsumerGrade) {
  const auto r = runOnSimulation("gait", 420, "consumer", "filter", 22);
  EXPECT_LE(errors(r, r.sim.options.static_s + 10).rms, 2.0);
}

// A lost lock: the filter starts with sensor 2 turned 150 deg about z and an
// initial uncertainty too small to come back by itself; the lock monitor
// finds the innovations far above the expected and re-locks from the link.
TEST(Filter, RelocksAfterALostLock) {
  const auto s = sim::simulate(test::simOptions("gait", 60, "good", 31));
  const auto still = initialStill(s.trial);
  const PreparedTrial prep = prepareTrial(s.trial, still);
  const LinkInputs in = makeLinkInputs(s.trial, prep, s.r1, s.r2, s.acc_bias1, s.acc_bias2);
  FilterOptions fo;
  fo.gyr_noise1 = prep.gyr_noise1;
  fo.gyr_noise2 = prep.gyr_noise2;
  fo.init_sigma2 = 1e-3;
  const Quat q2 = quatExp(Vec3(0.0, 0.0, 150.0 * kRadPerDeg)) * s.q_GS2[0];
  const FilterRun run = runFilter(in, fo, s.q_GS1[0], q2, initialCovariance(fo));
  ASSERT_FALSE(run.relock_samples.empty());
  auto err = [&](std::size_t k) {
    return rotationAngle(run.q_GS1[k].conjugate() * run.q_GS2[k], s.q_S1S2(k)) / kRadPerDeg;
  };
  const std::size_t first = run.relock_samples.front();
  EXPECT_GT(err(first - 1), 30.0);  // lost before the re-lock
  double worst_late = 0.0;
  for (std::size_t k = in.size() - 2000; k < in.size(); ++k) worst_late = std::max(worst_late, err(k));
  EXPECT_LT(worst_late, 2.0);
}

// No re-lock on a trial the filter tracks.
TEST(Filter, NoRelockWhenTracking) {
  const auto r = runOnSimulation("gait", 120, "consumer", "filter", 32);
  EXPECT_TRUE(r.res.filter_relock_times.empty());
}

// The calibration in the smoother (--calibrate): r estimated with the
// orientations lands within 1 cm on fast motion, and its reported 1-sigma is
// finite and small; with r and biases held it reports what it was given.
TEST(Smoother, CalibratesRWithTheOrientations) {
  const auto s = variedSimulation("jog", 120, "good", 33);
  const TrialCheck check = checkTrial(s.trial);
  PipelineOptions p;
  p.smoother.calibrate = true;
  p.smoother.fix_bias = true;
  const PipelineResult res = estimateJointAngles(s.trial, check, p);
  EXPECT_EQ(res.calibration_source, "smoother");
  EXPECT_LT((res.calibration.r1 - s.r1).norm(), 0.01);
  EXPECT_LT((res.calibration.r2 - s.r2).norm(), 0.01);
  ASSERT_EQ(res.calibration_covariance.rows(), 12);
  const double sd = std::sqrt(res.calibration_covariance(0, 0));
  EXPECT_GT(sd, 0.0);
  EXPECT_LT(sd, 0.01);
  // The held biases: zero rows in the covariance.
  const double held_norm = res.calibration_covariance.block<6, 6>(6, 6).norm();
  EXPECT_EQ(held_norm, 0.0);
  const auto q = res.relative();
  EXPECT_LT(rmsFrom(q, s, 500), 0.3);
}

// The default calibration (r and biases with the orientations) on jogging
// with heel strikes: with each link sample's noise including the angular
// acceleration's error, the angles are right; with equal weights the
// strikes' lever-term errors pull the biases away and the angles with them.
TEST(Smoother, DerivativeNoiseKeepsTheBiasesOnJogging) {
  const auto s = variedSimulation("jog", 90, "good", 8);
  const TrialCheck check = checkTrial(s.trial);
  auto run = [&](bool derivative_noise) {
    PipelineOptions p;
    p.smoother.link_derivative_noise = derivative_noise;
    const PipelineResult res = estimateJointAngles(s.trial, check, p);
    EXPECT_EQ(res.calibration_source, "smoother");
    const double db = std::max((res.calibration.b1 - s.acc_bias1).norm(),
                               (res.calibration.b2 - s.acc_bias2).norm());
    const auto q = res.relative();
    return std::make_pair(db, rmsFrom(q, s, 500));
  };
  const auto [db, rms] = run(true);
  const auto [db_flat, rms_flat] = run(false);
  // Measured: b off by 0.14 against 0.62 m/s^2 (the rest of 0.14 lies in
  // directions the angles barely depend on), 0.06 against 0.33 deg.
  EXPECT_LT(rms, 0.15);
  EXPECT_GT(db_flat, 2.0 * db);
  EXPECT_GT(rms_flat, 2.0 * rms);
}

// Slow robot motion (one 180-s randomised set-up, good grade): with the
// residuals in the global frame the calibration solve crept (Ceres' step
// ratio near 2 for every iteration: a curvature along near-common rotations
// that the cost lacks) and stopped 0.5 deg off; in the sensors' frames it
// converges.
TEST(Smoother, ConvergesOnSlowMotion) {
  const auto s = variedSimulation("robot", 180, "good", 9);
  const TrialCheck check = checkTrial(s.trial);
  PipelineOptions p;
  const PipelineResult sm = estimateJointAngles(s.trial, check, p);
  p.method = "filter";
  const PipelineResult fi = estimateJointAngles(s.trial, check, p);
  ASSERT_TRUE(sm.smoother);
  EXPECT_TRUE(sm.smoother->converged);
  EXPECT_LE(sm.smoother->calibration_iterations, 20);
  const double e_sm = rmsFrom(sm.relative(), s, 1500), e_fi = rmsFrom(fi.relative(), s, 1500);
  // Measured: 0.10 deg in 10 calibration iterations (before: 0.52 in 4, then
  // stopped; the filter 0.27, with that calibration), the filter 0.17.
  EXPECT_LT(e_sm, 0.2);
  EXPECT_LT(e_sm, e_fi);
}

// The first gyro-bias correction's prior from the still start (robot
// motion, good grade). With the true r given (seed 8) the smoother beats the
// filter; with 1 deg/s there and LM's old 1e8 trust radius it lost (0.151
// against 0.113 deg). With r estimated the prior keeps the calibration solve
// off a trade between that correction and the accelerometer biases (seed 4).
TEST(Smoother, FirstGyroBiasCorrectionRestsOnTheStillStart) {
  {
    const auto s = variedSimulation("robot", 180, "good", 8);
    const TrialCheck check = checkTrial(s.trial);
    PipelineOptions p;
    p.r1 = s.r1;
    p.r2 = s.r2;
    const double now = rmsFrom(estimateJointAngles(s.trial, check, p).relative(), s, 1500);
    p.method = "filter";
    const double filter = rmsFrom(estimateJointAngles(s.trial, check, p).relative(), s, 1500);
    // Measured: 0.105 deg, the filter 0.112 (with the 1 deg/s prior instead
    // of the still start's: 0.079; with the true r the prior does not help).
    EXPECT_LT(now, filter);
  }
  const auto s = variedSimulation("robot", 180, "good", 4);
  const TrialCheck check = checkTrial(s.trial);
  PipelineOptions p;
  auto run = [&](bool from_still) {
    p.smoother.bias_prior_from_still = from_still;
    return rmsFrom(estimateJointAngles(s.trial, check, p).relative(), s, 1500);
  };
  const double now = run(true), before = run(false);
  // Measured (the trial of `simulate robot --vary --seed 4`): 0.094 against
  // 0.133 deg.
  EXPECT_LT(now, 0.8 * before);
}

// The filter's calibration refined by the smoother's calibration solve
// (offline): on ergometer cycling the joint-centre fit leaves r centimetres
// off and the filter follows it. A calibration buffer (--online) keeps the
// fit's unless asked.
TEST(Filter, SmootherRefinesItsCalibrationOffline) {
  const auto s = variedSimulation("cycling", 90, "good", 4);
  const TrialCheck check = checkTrial(s.trial);
  auto run = [&](bool refine, double calib_s) {
    PipelineOptions p;
    p.method = "filter";
    p.smoother.calibrate = refine;
    p.stream.calib_s = calib_s;
    const PipelineResult res = estimateJointAngles(s.trial, check, p);
    const double dr = std::max((res.calibration.r1 - s.r1).norm(), (res.calibration.r2 - s.r2).norm());
    // The smoother's solve gives the start; else the alignment does (with its window).
    const Json al = pipelineReport(s.trial, check, p, res).at("initial_alignment");
    EXPECT_EQ(al.at("source"), res.filter_calibration ? "smoother" : "alignment");
    EXPECT_EQ(al.contains("window_end_s"), !res.filter_calibration);
    return std::make_tuple(res.calibration_source, dr, rmsFrom(res.relative(), s, 1500),
                           res.calibration_covariance.rows());
  };
  const auto [src, dr, rms, cov_rows] = run(true, 0.0);
  const auto [src_fit, dr_fit, rms_fit, cov_rows_fit] = run(false, 0.0);
  // Measured: 0.17 against 0.60 deg, r off by 0.14 against 0.94 cm.
  EXPECT_EQ(src, "smoother");
  EXPECT_EQ(cov_rows, 12);
  EXPECT_EQ(src_fit, "joint-centre fit");
  EXPECT_EQ(cov_rows_fit, 0);
  EXPECT_LT(rms, 0.3);
  EXPECT_LT(rms, 0.5 * rms_fit);
  EXPECT_LT(dr, 0.5 * dr_fit);
  const auto [src_window, dr_window, rms_window, cov_window] = run(true, 20.0);
  EXPECT_EQ(src_window, "joint-centre fit");
}

// With r and the biases all given, the filter starts from the smoother's
// solve with them held (offline over the whole trial, online over the
// calibration buffer), not from the still start's tilt: on consumer-grade
// chair rises the shank stays near vertical and its heading relative to the
// thigh shows only while rising (from the tilt: 21.6 deg on this trial).
/// The filter with the simulation's true r and accelerometer biases given.
PipelineOptions filterWithTheTrueCalibration(const sim::Simulation& s) {
  PipelineOptions p;
  p.method = "filter";
  p.r1 = s.r1;
  p.r2 = s.r2;
  p.acc_bias1 = s.acc_bias1;
  p.acc_bias2 = s.acc_bias2;
  return p;
}

TEST(Filter, GivenCalibrationStartsFromTheSmoother) {
  const auto s = variedSimulation("chair", 180, "consumer", 8);
  const TrialCheck check = checkTrial(s.trial);
  const PipelineOptions p = filterWithTheTrueCalibration(s);
  PipelineOptions on = p;
  on.stream.calib_s = 20.0;  // a calibration buffer, as --online
  for (const PipelineOptions& o : {p, on}) {
    const PipelineResult res = estimateJointAngles(s.trial, check, o);
    EXPECT_FALSE(res.alignment);
    EXPECT_FALSE(res.filter_calibration);  // nothing refined
    EXPECT_EQ(res.calibration_source, "given");
    EXPECT_EQ(pipelineReport(s.trial, check, o, res).at("initial_alignment").at("source"),
              "smoother");
    // Measured: 1.14 deg offline, 1.16 online (2.9 and 3.0 with the raw
    // Jacobian of FilterOptions::jacobian_lowpass).
    EXPECT_LT(rmsFrom(res.relative(), s, 2500), 3.0) << "calib_s " << o.stream.calib_s;
  }
}

// Chair rises: the biases trade against the relative orientation in the
// quasi-static poses. The directions the link leaves open are found and
// held at the joint-centre fit's values; fast 3-D motion holds none.
TEST(Smoother, HoldsTheBiasDirectionsTheLinkLeavesOpen) {
  for (const char* motion : {"chair", "arbitrary"}) {
    const auto s = variedSimulation(motion, 90, "good", 3);
    const PipelineResult res = estimateJointAngles(s.trial, checkTrial(s.trial), {});
    ASSERT_TRUE(res.smoother && res.joint_center);
    ASSERT_EQ(res.smoother->weak_bias.size(), 1u);
    const WeakBiasAnalysis& w = res.smoother->weak_bias[0];
    for (int i = 1; i < 6; ++i) EXPECT_LE(w.sigma(i - 1), w.sigma(i)) << motion;
    if (std::string(motion) == "arbitrary") {
      EXPECT_EQ(w.held, 0);
      continue;
    }
    ASSERT_GE(w.held, 1);
    Vec6 moved;
    moved << res.calibration.b1 - res.joint_center->acc_bias1,
        res.calibration.b2 - res.joint_center->acc_bias2;
    const Eigen::MatrixXd V = w.directions.rightCols(w.held);
    EXPECT_LT((V.transpose() * moved).cwiseAbs().maxCoeff(), 2e-3);
    EXPECT_GT(moved.norm(), 1e-3);  // the other directions were estimated
  }
}

// Near-hinge motion that is not a hinge: an ergometer's knee (seed 1 of
// `simulate cycling --vary`) with noise-free gyros, which the joint-centre fit
// calls near-hinge. The closest point on the axis is not the joint centre;
// held there (hinge_sigma 1 mm, before 2026-12-23) the biases and the relative
// tilt took up the difference: 1.33 deg, against 0.29 with the 5-cm prior.
TEST(Smoother, NearHingeJointCentreIsNotHeldAtTheClosestPoint) {
  sim::SimulationOptions o = variedOptions("cycling", 180, "good", 1);
  o.grade.gyr_noise = 0.0;
  o.grade.gyr_bias_rw = 0.0;
  const auto s = sim::simulate(o);
  const auto k0 = static_cast<std::size_t>(o.static_s * o.rate_hz);
  PipelineOptions held;
  held.smoother.hinge_sigma = 1e-3;
  const PipelineResult a = estimateJointAngles(s.trial, checkTrial(s.trial), {});
  const PipelineResult b = estimateJointAngles(s.trial, checkTrial(s.trial), held);
  ASSERT_TRUE(a.joint_center && a.joint_center->hinge);  // the prior is in play
  EXPECT_LT(rmsFrom(a.relative(), s, k0), 0.5);
  EXPECT_GT(rmsFrom(b.relative(), s, k0), 1.0);
}

// What a held direction's offset says: give the biases, then the same plus
// 0.1 m/s^2 along the held direction of the largest offset; the two answers differ by
// about a constant rotation of the reported size (the link absorbs the bias
// error by turning the child), and the report warns of the direction.
TEST(Smoother, HeldBiasDirectionPredictsTheAngleOffset) {
  const auto s = variedSimulation("chair", 90, "consumer", 1);
  const TrialCheck check = checkTrial(s.trial);
  const PipelineResult res = estimateJointAngles(s.trial, check, {});
  ASSERT_TRUE(res.smoother);
  const WeakBiasAnalysis& w = res.smoother->weak_bias.at(0);
  ASSERT_GE(w.held, 2);
  int i = 5;
  for (int c = 6 - w.held; c < 6; ++c) {
    if (w.offset_deg(c) > w.offset_deg(i)) i = c;
  }
  const Json report = pipelineReport(s.trial, check, {}, res);
  ASSERT_EQ(report.at("warnings").size(), 1u);
  EXPECT_NE(report.at("warnings")[0].get<std::string>().find("undetermined"), std::string::npos);
  EXPECT_EQ(report.at("solver").at("bias_directions").at("held_directions").size(),
            static_cast<std::size_t>(w.held));
  const Vec6 v = w.directions.col(i);
  PipelineOptions a;
  a.acc_bias1 = res.calibration.b1;
  a.acc_bias2 = res.calibration.b2;
  PipelineOptions b = a;
  *b.acc_bias1 += 0.1 * v.head<3>();
  *b.acc_bias2 += 0.1 * v.tail<3>();
  const std::vector<Quat> qa = estimateJointAngles(s.trial, check, a).relative();
  const std::vector<Quat> qb = estimateJointAngles(s.trial, check, b).relative();
  double sum = 0.0;
  const std::size_t k0 = qa.size() / 10;
  for (std::size_t k = k0; k < qa.size(); ++k) sum += test::angleDeg(qa[k], qb[k]);
  const double mean = sum / static_cast<double>(qa.size() - k0);
  // Measured: 2 held, 0.81 deg reported, the answers 0.83 deg apart.
  EXPECT_GT(w.offset_deg(i), 0.3);
  EXPECT_NEAR(mean, w.offset_deg(i), 0.3 * w.offset_deg(i));
}

// The calibration's covariance by block elimination in time order equals
// ceres::Covariance's (sparse QR of the Jacobian) on the same problem.
TEST(Smoother, CalibrationCovarianceMatchesCeres) {
  const auto s = variedSimulation("arbitrary", 40, "good", 12);
  const TrialCheck check = checkTrial(s.trial);
  PipelineOptions p;
  p.smoother.threads = 1;
  p.smoother.calibration_rate_hz = 0.0;  // one problem, at the full rate
  const PipelineResult a = estimateJointAngles(s.trial, check, p);
  p.smoother.covariance_by_ceres = true;
  const PipelineResult b = estimateJointAngles(s.trial, check, p);
  ASSERT_EQ(a.calibration_covariance.rows(), 12);
  ASSERT_EQ(b.calibration_covariance.rows(), 12);
  for (Eigen::Index i = 0; i < 12; ++i) {
    const double sa = std::sqrt(a.calibration_covariance(i, i));
    const double sb = std::sqrt(b.calibration_covariance(i, i));
    EXPECT_GT(sa, 0.0);
    EXPECT_NEAR(sa / sb, 1.0, 1e-6) << i;
  }
  const Eigen::MatrixXd d = a.calibration_covariance - b.calibration_covariance;
  EXPECT_LT(d.cwiseAbs().maxCoeff(), 1e-6 * b.calibration_covariance.cwiseAbs().maxCoeff());
}

// Any rate: at 1 kHz the smoother solves at 200 Hz (every 5th link, gyro
// steps composed) and interpolates along the gyro; the filter updates the
// link at 200 Hz with the angular acceleration over 5-sample spacing. Both
// as accurate as at 100 Hz (0.1-0.2 deg on this gait).
TEST(AnyRate, OneKilohertzGait) {
  const auto s = variedSimulation("gait", 40, "good", 35, 1000.0);
  const TrialCheck check = checkTrial(s.trial);
  for (const char* method : {"smooth", "filter"}) {
    PipelineOptions p;
    p.method = method;
    const PipelineResult res = estimateJointAngles(s.trial, check, p);
    if (res.smoother) {
      EXPECT_NEAR(res.smoother->solved_rate_hz, 200.0, 1e-9);
    }
    const auto q = res.relative();
    ASSERT_EQ(q.size(), s.trial.size());
    const std::size_t k0 = static_cast<std::size_t>((s.options.static_s + 10.0) * 1000.0);
    EXPECT_LT(rmsFrom(q, s, k0), 0.4) << method;
  }
}

TEST(Filter, SlowRobotHalfSpeed) {
  const auto r = runOnSimulation("robot", 300, "good", "filter", 23, 0.5);
  EXPECT_LE(errors(r, r.sim.options.static_s + 10).rms, 1.5);
}

// The filter's reported 1-sigma should cover the actual error most of the
// time once converged (a consistency check of P, loose: 3 sigma, 95 %).
TEST(Filter, SigmaCoversTheError) {
  const auto r = runOnSimulation("arbitrary", 120, "good", "filter", 28);
  const auto q = r.res.relative();
  std::size_t inside = 0, n = 0;
  for (std::size_t k = 3000; k < q.size(); ++k) {
    const Vec3 err = quatLog(r.sim.q_S1S2(k).conjugate() * q[k]);  // about S1 axes
    const Vec3& s = r.res.sigma_rel[k];
    inside += (err.cwiseAbs().array() <= 3.0 * s.array()).all() ? 1 : 0;
    ++n;
  }
  EXPECT_GT(static_cast<double>(inside) / static_cast<double>(n), 0.95);
}

// Standing still, the relative rotation about gravity is unobservable: the
// link's vectors are gravity on both sides. With the measured (noisy)
// vectors in the Jacobian the filter still gains information about it
// (FilterOptions::jacobian_lowpass); with them low-passed it gains less.
TEST(Filter, StandingStillGivesNoHeadingInformation) {
  auto heading_sigma = [](double lowpass_hz) {
    FilterOptions o;
    o.jacobian_lowpass1_hz = o.jacobian_lowpass2_hz = lowpass_hz;
    const double dt = 0.01;
    JointOrientationFilter f(o, dt, Quat::Identity(), Quat::Identity(), initialCovariance(o));
    std::mt19937 rng(3);
    std::normal_distribution<double> n(0.0, 0.25);  // m/s^2 per axis: noise and lever term
    auto noisy = [&] { return Vec3(Vec3(0, 0, 9.81) + Vec3(n(rng), n(rng), n(rng))); };
    for (int k = 0; k < 1000; ++k) {  // 10 s
      if (k > 0) f.predict(Vec3::Zero(), Vec3::Zero());
      f.update(noisy(), noisy());
    }
    return f.relativeSigma().z();
  };
  const double raw = heading_sigma(0.0), lowpassed = heading_sigma(5.0);
  // Measured (1-sigma about gravity after 10 s, 0.30 rad at the start):
  // 0.039 rad from the raw vectors, 0.063 low-passed at 5 Hz (0.081 at 2 Hz):
  // less, not none, of the information that is not there.
  EXPECT_LT(raw, 0.05);
  EXPECT_GT(lowpassed, 1.4 * raw);
}

// Consumer-grade chair rises with the true calibration given: the relative
// heading about the near-vertical shank wandered with the raw vectors in the
// Jacobian (15.2 deg RMS on this seed, 4.6 low-passed) while the filter's
// start from the smoother had 0.3 rad of initial sigma; with the start's
// own (FilterOptions::init_sigma_smoothed) it keeps the heading either way.
TEST(Filter, ConsumerChairRisesKeepTheHeading) {
  const auto s = variedSimulation("chair", 180, "consumer", 6);
  const TrialCheck check = checkTrial(s.trial);
  auto rms = [&](bool lowpass, double sigma) {
    PipelineOptions p = filterWithTheTrueCalibration(s);
    p.filter.jacobian_lowpass = lowpass;
    p.filter.init_sigma_smoothed = sigma;
    return rmsFrom(estimateJointAngles(s.trial, check, p).relative(), s, 1500);
  };
  // Measured: 2.58 (low-passed) and 2.82 deg (raw); with 0.3 rad 4.62 and 15.18.
  EXPECT_LT(rms(true, 0.02), 3.5);
  EXPECT_LT(rms(false, 0.02), 3.5);
  EXPECT_GT(rms(false, 0.3), 7.0);
}

// The filter's start from the smoother's solve is within a fraction of a
// degree; with 0.3 rad of initial sigma on sensor 2 the still start's link
// (gravity alone, the heading unobservable but given a spurious share by the
// vectors' noise) turned the relative heading by 4.5 deg RMS in the first
// 5 s (gait, this seed) before any motion; with the start's own sigma it
// stays (FilterOptions::init_sigma_smoothed).
TEST(Filter, StillStartKeepsTheSmoothersStart) {
  const auto s = variedSimulation("gait", 40, "good", 6);
  const TrialCheck check = checkTrial(s.trial);
  auto still_rms = [&](double sigma) {
    PipelineOptions p;
    p.method = "filter";
    p.filter.init_sigma_smoothed = sigma;
    const PipelineResult res = estimateJointAngles(s.trial, check, p);
    EXPECT_FALSE(res.alignment);  // started from the smoother's calibration solve
    const auto q = res.relative();
    double sum = 0.0;
    const auto n = static_cast<std::size_t>(4.5 * s.trial.rate_hz);  // the still start: 5 s
    for (std::size_t k = 0; k < n; ++k) sum += std::pow(test::angleDeg(q[k], s.q_S1S2(k)), 2);
    return std::sqrt(sum / static_cast<double>(n));
  };
  // Measured: 0.13 against 4.31 deg.
  EXPECT_LT(still_rms(0.02), 0.6);
  EXPECT_GT(still_rms(0.3), 2.0);
}

TEST(EstimatorCli, SmoothWritesAnglesAndReport) {
  test::TempDir d;
  const std::string trial = test::sourcePath("sample_data/sim_gait.csv");
  const auto r = test::runJointkin("-q smooth '" + trial + "' -o '" + d.file("a.csv") +
                                   "' --report '" + d.file("r.json") + "'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const AnglesTable t = readAnglesCsv(d.file("a.csv"));
  EXPECT_EQ(t.t.size(), 3000u);
  const std::string head = test::readText(d.file("a.csv")).substr(0, 80);
  EXPECT_EQ(head.substr(0, head.find('\n')),
            "t,q_w,q_x,q_y,q_z,angle_x_deg,angle_y_deg,angle_z_deg");
  for (const auto& q : t.q_S1S2) ASSERT_GE(q.w(), 0.0);
  const auto rep = json::parseFile(d.file("r.json"));
  for (const char* k : {"method", "input", "samples", "rate_hz", "r1", "r2", "solver", "time_s"}) {
    EXPECT_TRUE(rep.contains(k)) << k;
  }
  EXPECT_TRUE(rep.at("solver").contains("iterations"));
  EXPECT_TRUE(rep.at("solver").contains("final_cost"));
}

// (r given as sample_data/sim_gait.json has it, rounded: a given r far off
// leaves the angles tens of degrees off and is refused, below.)
TEST(EstimatorCli, FilterToStdoutWithSigmaColumns) {
  const auto r = test::runJointkin("-q filter '" + test::sourcePath("sample_data/sim_gait.csv") +
                                   "' -o - --r1 0.119,0.147,0.034 --r2 -0.077,0.145,-0.019");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.out.substr(0, r.out.find('\n')),
            "t,q_w,q_x,q_y,q_z,angle_x_deg,angle_y_deg,angle_z_deg,sigma_x_deg,sigma_y_deg,"
            "sigma_z_deg");
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 3001);
}

// A given r 10-20 cm off the truth: the smoother's angles were 24 deg RMS
// off, the filter's 47, with exit 0. The heading's profile at such an
// estimate is flat (another heading fits as well or better), so both are
// refused now, and the message names the given r as a cause.
TEST(EstimatorCli, AGivenRTheDataContradictIsRefused) {
  for (const char* method : {"smooth", "filter"}) {
    const auto r = test::runJointkin(std::string("-q ") + method + " '" +
                                     test::sourcePath("sample_data/sim_gait.csv") +
                                     "' -o - --r1 0.0,0.1,0.2 --r2 0.0,-0.1,0.15");
    EXPECT_EQ(r.exit_code, 1) << method;
    EXPECT_NE(r.err.find("a given r or biases the data contradict"), std::string::npos) << r.err;
    EXPECT_EQ(r.out, "") << method;
  }
}

// Offline and --online read the same rows and write the same columns; with
// r and the biases given both start from the smoother's solve, offline over
// the whole trial, online over the first 20 s, so the angles differ slightly.
TEST(EstimatorCli, OnlineAndOfflineWithAGivenCalibration) {
  test::TempDir d;
  const std::string trial = test::sourcePath("sample_data/sim_gait.csv");
  // (The sample trial's true r and biases, sample_data/sim_gait.json: a
  // given r 15-20 cm off it is refused offline, "the link does not fit".)
  const std::string r =
      " --r1 0.119,0.147,0.034 --r2 -0.077,0.145,-0.019 --acc-bias1 0.02,0.02,-0.02 --acc-bias2 "
      "0.02,-0.02,0.02";
  const auto off = test::runJointkin("-q filter '" + trial + "' -o - --report '" +
                                     d.file("off.json") + "'" + r);
  const auto on = test::runJointkin("-q filter --online" + r, trial);
  ASSERT_EQ(off.exit_code, 0) << off.err;
  ASSERT_EQ(on.exit_code, 0) << on.err;
  EXPECT_EQ(std::count(on.out.begin(), on.out.end(), '\n'),
            std::count(off.out.begin(), off.out.end(), '\n'));
  EXPECT_EQ(on.out.substr(0, on.out.find('\n')), off.out.substr(0, off.out.find('\n')));
  EXPECT_EQ(json::parseFile(d.file("off.json")).at("initial_alignment").at("source"), "smoother");
  // Without r: the stream calibrates on its first 20 s and then streams.
  const auto cal = test::runJointkin("-q filter --online", trial);
  ASSERT_EQ(cal.exit_code, 0) << cal.err;
  EXPECT_EQ(std::count(cal.out.begin(), cal.out.end(), '\n'), 3001);
}

// A bad row after the calibration window: everything before it is written,
// the message names the line, exit code 2. Before the window is full there
// is no calibration: the header alone (as a stream that ends there fails).
TEST(EstimatorCli, OnlineBadRowFlushesAndExits2) {
  test::TempDir d;
  const std::string text = test::readText(test::sourcePath("sample_data/sim_gait.csv"));
  for (const int rows : {2500, 1000}) {
    std::size_t pos = 0;
    for (int i = 0; i < rows + 1; ++i) pos = text.find('\n', pos) + 1;  // header + rows
    test::writeText(d.file("bad.csv"), text.substr(0, pos) + "10.0,1,2,x,4,5,6,7,8,9,10,11,12\n");
    const auto r = test::runJointkin("filter --online --r1 0.01,0.07,0.2 --r2 0.02,-0.06,-0.14",
                                     d.file("bad.csv"));
    EXPECT_EQ(r.exit_code, 2);
    EXPECT_NE(r.err.find("<stdin>:" + std::to_string(rows + 2) + ":4: column 'acc1_z': not a number: 'x'"),
              std::string::npos)
        << r.err;
    // The 20-s window holds 2000 rows.
    EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), rows > 2000 ? rows + 1 : 1);
  }
}

// A stream that ends before its calibration window is full fails (exit 1),
// as the chain stream does; push() after finish() is refused.
TEST(EstimatorCli, OnlineStreamShorterThanItsWindowFails) {
  test::TempDir d;
  const std::string text = test::readText(test::sourcePath("sample_data/sim_gait.csv"));
  std::size_t pos = 0;
  for (int i = 0; i < 1001; ++i) pos = text.find('\n', pos) + 1;  // 10 s
  test::writeText(d.file("short.csv"), text.substr(0, pos));
  const auto r = test::runJointkin("filter --online", d.file("short.csv"));
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find("before the filter's calibration window of 20 s was full"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("--calib-seconds"), std::string::npos) << r.err;
  StreamFilterOptions so;
  so.calib_s = 0.0;
  StreamFilter sf(so, "x");
  std::vector<AngleRow> out;
  TrialRow row;
  for (int k = 0; k < 200; ++k) {
    row.t = 0.01 * k;
    row.acc1 = row.acc2 = Vec3(0.0, 0.0, 9.81);
    row.gyr1 = row.gyr2 = Vec3(0.01 * k, 0.0, 0.0);
    sf.push(row, out);
  }
  try {
    sf.finish(out);
  } catch (const EstimationError&) {
  }
  EXPECT_THROW(sf.push(row, out), std::logic_error);
  EXPECT_THROW(sf.finish(out), std::logic_error);
}

/// `jointkin METHOD PRE.csv -o OUT.csv --ref PRE_ref.csv --report OUT.json`
/// in d (METHOD may carry global flags: "-q filter").
test::CommandResult runScored(const test::TempDir& d, const std::string& method,
                              const std::string& pre, const std::string& out) {
  return test::runJointkin(method + " '" + d.file(pre + ".csv") + "' -o '" + d.file(out + ".csv") +
                           "' --ref '" + d.file(pre + "_ref.csv") + "' --report '" +
                           d.file(out + ".json") + "'");
}

/// The RMS angle error against the reference in the report OUT.json.
double reportedRms(const Json& rep) {
  return rep.at("evaluation").at("error_angle_deg").at("rms").get<double>();
}

// A calibration solve that does not converge from the filter's start (an
// accelerometer 12 ms behind its gyro locked the start filter far off: exit 1
// "did not converge in 100 iterations" before) is solved again from a start
// that trusts the link less, and the answer is right; the offline filter's
// calibration solve likewise (before, it ran from the joint-centre fit: 4.6
// deg RMS on this trial).
TEST(EstimatorCli, SmootherThatDoesNotConvergeIsSolvedAgain) {
  test::TempDir d;
  auto r = test::runJointkin("-q simulate gait --duration 180 --seed 1 --vary --acc-lag 12 -o " +
                             ("'" + d.file("g") + "'"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = runScored(d, "smooth", "g", "a");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("solved again from a start that trusts the link less"), std::string::npos) << r.err;
  EXPECT_LT(reportedRms(json::parseFile(d.file("a.json"))), 0.5);
  r = runScored(d, "filter", "g", "f");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("the calibration solve did not converge from the filter's start"), std::string::npos)
      << r.err;
  EXPECT_LT(reportedRms(json::parseFile(d.file("f.json"))), 1.0);
}

// Sensor 2's accelerometer 12 ms behind, sensor 1's not: the start filter
// locked off, the solve converged 55 deg away (exit 0), and the link's lag
// profile ran to the grid's edge; solved again from a start that trusts the
// link less, the angles are right and the lag found.
TEST(EstimatorCli, ALagProfileAtTheEdgeIsSolvedAgain) {
  test::TempDir d;
  auto r = test::runJointkin("-q simulate gait --duration 180 --seed 3 --acc-lag 0,12 -o '" +
                             d.file("g") + "'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = runScored(d, "smooth", "g", "a");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("the link preferred accelerometer shifts beyond"), std::string::npos) << r.err;
  const Json rep = json::parseFile(d.file("a.json"));
  EXPECT_LT(reportedRms(rep), 0.5);
  EXPECT_NEAR(rep.at("acc_lag").at("compensated_s").at(1).get<double>(), 0.012, 0.001);
  // The offline filter's calibration solve likewise (3.98 deg with exit 0
  // before; 0.071 now, the lags -0.2 / 11.9 ms).
  r = runScored(d, "filter", "g", "f");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("the link preferred accelerometer shifts beyond"), std::string::npos) << r.err;
  const Json frep = json::parseFile(d.file("f.json"));
  EXPECT_LT(reportedRms(frep), 0.5);
  EXPECT_NEAR(frep.at("acc_lag").at("compensated_s").at(1).get<double>(), 0.012, 0.001);
}

// An accelerometer 35 ms behind its gyro, beyond the lag profile's +-25 ms
// (+-2.5 samples at 100 Hz): the link prefers the grid's edge from every
// start (30 / 0 ms, z 21 on this trial), so the estimate is refused, naming
// the flag, and no output is written; the lags given, the trial is solved
// (0.037 deg measured).
TEST(EstimatorCli, ALagBeyondTheGridIsRefusedAndSolvedWhenGiven) {
  test::TempDir d;
  auto r = test::runJointkin("-q simulate gait --vary --seed 2 --duration 120 --acc-lag 35,5 -o '" +
                             d.file("g") + "'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = runScored(d, "smooth", "g", "a");
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find("prefers accelerometer shifts beyond +-25 ms"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("(--acc-lag)"), std::string::npos) << r.err;
  EXPECT_FALSE(test::fs::exists(d.file("a.csv")));
  EXPECT_FALSE(test::fs::exists(d.file("a.json")));
  r = test::runJointkin("smooth '" + d.file("g.csv") + "' -o '" + d.file("b.csv") + "' --ref '" +
                        d.file("g_ref.csv") + "' --report '" + d.file("b.json") + "' --acc-lag 35,5");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_LT(reportedRms(json::parseFile(d.file("b.json"))), 0.1);
}

// A jog whose sensor-1 accelerometer lags 12 ms: the smoother's start
// locked off from the first two starts (link sigma 0.2 and 0.5 m/s^2, each
// 100 iterations without converging: exit 1 before); from the third (1.25)
// it converges and the lag rounds follow. And a lag that locked the offline
// filter's first pass off flattened the heading profile that pass made: the
// heading is judged on the estimate the rounds end with (refused before;
// now 0.106 deg, the lags found).
TEST(EstimatorCli, LaggedJogsAreSolved) {
  test::TempDir d;
  auto r = test::runJointkin("-q simulate jog --vary --seed 1 --duration 180 --acc-lag 12.25,0.31 -o '" +
                             d.file("j1") + "'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = runScored(d, "smooth", "j1", "a");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("trusts the link less (1.25 m/s^2)"), std::string::npos) << r.err;
  Json rep = json::parseFile(d.file("a.json"));
  EXPECT_LT(reportedRms(rep), 0.5);
  EXPECT_NEAR(rep.at("acc_lag").at("compensated_s").at(0).get<double>(), 0.01225, 0.001);
  r = test::runJointkin("-q simulate jog --vary --seed 3 --duration 180 --acc-lag 3.76,5.13 -o '" +
                        d.file("j3") + "'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = runScored(d, "-q filter", "j3", "f");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  rep = json::parseFile(d.file("f.json"));
  EXPECT_LT(reportedRms(rep), 0.5);
  EXPECT_NEAR(rep.at("acc_lag").at("compensated_s").at(1).get<double>(), 0.00513, 0.001);
}

// A link that fits less well everywhere is not yet one that fits nowhere:
// streamed online, where no lag is compensated, a gait whose accelerometers
// lag 12 ms keeps its innovations 2-3 times their size (median NIS 16.9)
// without ever losing its lock: 3.6 deg RMS (0.28 without the lag), exit 0
// with a warning that names the lag; the bound for a filter that keeps its
// lock stays 100.
TEST(EstimatorCli, ALaggedStreamThatKeepsItsLockIsNotRefused) {
  test::TempDir tmp;
  const std::string p = tmp.file("lag");
  ASSERT_EQ(test::runJointkin("-q simulate gait --vary --seed 1 --duration 90 --acc-lag 12 -o '" + p + "'").exit_code, 0);
  const auto r = test::runJointkin("filter --online", p + ".csv");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("the angles may be off by degrees; an accelerometer lagging its gyro (--acc-lag"),
            std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("lost its lock"), std::string::npos) << r.err;
  // Without the lag: no such warning.
  ASSERT_EQ(test::runJointkin("-q simulate gait --vary --seed 1 --duration 90 -o '" + p + "0'").exit_code, 0);
  EXPECT_EQ(test::runJointkin("filter --online", p + "0.csv").err.find("may be off by degrees"), std::string::npos);
}

// A gyro read in the wrong unit (rad/s data with --gyr-unit deg/s: rates 57
// times too small) made angles 26-34 deg off with exit 0 where the heading
// check let it through (simulate gait --vary, seeds 2 and 3): the link's
// innovations are then about 30 times their expected size everywhere, and
// both estimators refuse, naming the flag; the right unit passes.
TEST(EstimatorCli, GyroInTheWrongUnitIsRefused) {
  test::TempDir d;
  const std::string g = "'" + d.file("g") + "'";
  auto r = test::runJointkin("-q simulate gait --duration 90 --seed 2 --vary -o " + g);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  for (const char* method : {"smooth", "filter"}) {
    r = test::runJointkin(std::string("-q ") + method + " '" + d.file("g.csv") +
                          "' --gyr-unit deg/s -o '" + d.file("x.csv") + "'");
    EXPECT_EQ(r.exit_code, 1) << method;
    EXPECT_NE(r.err.find("the link does not fit the data anywhere in the trial"), std::string::npos)
        << r.err;
    EXPECT_NE(r.err.find("(--gyr-unit)"), std::string::npos) << r.err;
    EXPECT_FALSE(test::fs::exists(d.file("x.csv")));
    r = test::runJointkin(std::string("-q ") + method + " '" + d.file("g.csv") + "' -o '" +
                          d.file("x.csv") + "' --report '" + d.file("x.json") + "'");
    ASSERT_EQ(r.exit_code, 0) << method << r.err;
    EXPECT_LT(json::parseFile(d.file("x.json")).at("filter").at("median_nis").get<double>(), 10.0);
    test::fs::remove(d.file("x.csv"));
  }
  // Online: its rows are out as they come, but the run fails at the end (it
  // streamed with exit 0 at a median NIS of 2e3).
  r = test::runJointkin("-q filter --online --gyr-unit deg/s", d.file("g.csv"));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("the filter's link innovations are typically"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("(--gyr-unit)"), std::string::npos) << r.err;
  EXPECT_EQ(test::runJointkin("-q filter --online", d.file("g.csv")).exit_code, 0);
  // A given lag is not applied online: refused, not ignored.
  r = test::runJointkin("-q filter --online --acc-lag 10", d.file("g.csv"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--acc-lag is for offline runs"), std::string::npos) << r.err;
}

TEST(EstimatorCli, NoExcitationIsExit1AndNoOutput) {
  test::TempDir d;
  std::string s =
      "t,acc1_x,acc1_y,acc1_z,gyr1_x,gyr1_y,gyr1_z,acc2_x,acc2_y,acc2_z,gyr2_x,gyr2_y,gyr2_z\n";
  for (int k = 0; k < 3000; ++k) s += std::to_string(k * 0.01) + ",0,0,9.81,0,0,0,0,0,9.81,0,0,0\n";
  test::writeText(d.file("still.csv"), s);
  const auto r =
      test::runJointkin("smooth '" + d.file("still.csv") + "' -o '" + d.file("o.csv") + "'");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("not enough excitation"), std::string::npos) << r.err;
  EXPECT_FALSE(test::fs::exists(d.file("o.csv")));
}

TEST(EstimatorCli, HalfGivenRIsBadUsage) {
  const auto r = test::runJointkin("smooth '" + test::sourcePath("sample_data/sim_gait.csv") +
                                   "' -o - --r1 0,0,0.1");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("give both --r1 and --r2"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace jointkin
