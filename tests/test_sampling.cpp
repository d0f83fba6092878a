// jointkin tests: channels sampled at a native rate of their own and
// interpolated onto the trial's grid (model/sampling.hpp), as the
// simulator makes them (SimulationOptions::acc_native_hz, ...).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "jointkin/estimation/pipeline.hpp"
#include "jointkin/io/trial_csv.hpp"
#include "jointkin/model/sampling.hpp"
#include "jointkin/model/trial_check.hpp"
#include "jointkin/simulate/simulator.hpp"
#include "test_util.hpp"

namespace jointkin {
namespace {

sim::Simulation gait(double duration_s, double acc_hz, double gyr_hz, const std::string& interp,
                     unsigned seed = 3) {
  sim::SimulationOptions o = test::simOptions("gait", duration_s, "good", seed);
  o.vary = true;
  o.acc_native_hz = acc_hz;
  o.gyr_native_hz = gyr_hz;
  o.interp = interp;
  return sim::simulate(o);
}

double rmsDeg(const std::vector<Quat>& q1, const std::vector<Quat>& q2, const sim::Simulation& s,
              std::size_t from) {
  double ss = 0.0;
  std::size_t n = 0;
  for (std::size_t k = from; k < q1.size(); ++k, ++n) {
    const double e = test::angleDeg(q1[k].conjugate() * q2[k], s.q_S1S2(k));
    ss += e * e;
  }
  return std::sqrt(ss / static_cast<double>(n));
}

// The native rates come back from the samples alone: linear interpolation
// from 25.8 Hz, sample-and-hold from 20 Hz; a channel at the grid's rate,
// one at 49.8 Hz (no three grid samples between two native ones) and a
// quantized channel are native.
TEST(Sampling, NativeRatesAreFound) {
  const sim::Simulation lin = gait(60.0, 25.8, 49.8, "linear");
  const TrialSampling s = detectSampling(lin.trial);
  for (const SensorSampling* ss : {&s.sensor1, &s.sensor2}) {
    EXPECT_EQ(ss->acc.kind, "linear");
    EXPECT_NEAR(ss->acc.native_hz, 25.8, 0.1);
    EXPECT_FALSE(ss->gyr.resampled()) << ss->gyr.native_hz;
  }
  const sim::Simulation hold = gait(60.0, 20.0, 0.0, "hold");
  const TrialSampling h = detectSampling(hold.trial);
  EXPECT_EQ(h.sensor1.acc.kind, "hold");
  EXPECT_NEAR(h.sensor1.acc.native_hz, 20.0, 0.1);
  EXPECT_FALSE(h.sensor1.gyr.resampled());

  const sim::Simulation clean = gait(60.0, 0.0, 0.0, "linear");
  EXPECT_FALSE(detectSampling(clean.trial).any());
  ImuTrial quantized = clean.trial;
  quantized.acc1 = (quantized.acc1 / 0.01).array().round() * 0.01;  // a 10-mm/s^2 LSB
  quantized.gyr1 = (quantized.gyr1 / 0.001).array().round() * 0.001;
  EXPECT_FALSE(detectSampling(quantized).any());
  for (const char* set : {"1D_01", "2D_01"}) {
    const ImuTrial rec = readTrialCsv(test::sourcePath(std::string("tests/data/dfjimu/") + set + ".csv"));
    EXPECT_FALSE(detectSampling(rec).any()) << set;
  }
}

// The simulator's lag: with noise-free sensors and native rates at the
// grid's, sensor 2's accelerometer 20 ms behind its gyro is the clean one
// two samples earlier; its gyro is untouched.
TEST(Sampling, SimulatedLagDelaysTheAccelerometer) {
  sim::SimulationOptions o = test::simOptions("robot", 20.0, "ideal", 1);
  const sim::Simulation clean = sim::simulate(o);
  o.acc_lag2_s = 0.02;
  const sim::Simulation lag = sim::simulate(o);
  for (Eigen::Index k = 600; k < 1900; k += 97) {
    EXPECT_LT((lag.trial.acc2.col(k) - clean.trial.acc2.col(k - 2)).norm(), 1e-9) << k;
    EXPECT_LT((lag.trial.acc1.col(k) - clean.trial.acc1.col(k)).norm(), 1e-9) << k;
    EXPECT_LT((lag.trial.gyr2.col(k) - clean.trial.gyr2.col(k)).norm(), 1e-9) << k;
  }
  EXPECT_THROW(sim::simulateLimb(o), InputError);
}

// The native samples come back from an interpolated channel, and a cubic
// spline through them is much closer to the signal than the interpolation
// was: a 1.2-Hz rotation of gravity and a 4-Hz ripple, sampled at 25.8 Hz
// (off the grid) and at 25 Hz (on every fourth sample), linearly and by
// sample-and-hold onto 100 Hz.
TEST(Sampling, ResampledChannelsAreInterpolatedAgainFromTheirNativeSamples) {
  const double rate = 100.0;
  const auto signal = [](double t) {
    const double a = 1.0 * std::sin(2.0 * M_PI * 1.2 * t);
    return Eigen::Vector3d(9.81 * std::cos(a), 9.81 * std::sin(a), 0.8 * std::sin(2.0 * M_PI * 4.0 * t + 0.3));
  };
  const Eigen::Index n = 6000;
  Eigen::Matrix3Xd truth(3, n);
  for (Eigen::Index k = 0; k < n; ++k) truth.col(k) = signal(static_cast<double>(k) / rate);
  for (const double fn : {25.8, 25.0}) {
    for (const std::string kind : {"linear", "hold"}) {
      Eigen::Matrix3Xd x(3, n);
      for (Eigen::Index k = 0; k < n; ++k) {
        const double t = static_cast<double>(k) / rate;
        const double j = std::floor(t * fn + 1e-9);
        const double t0 = j / fn, t1 = (j + 1.0) / fn;
        x.col(k) = kind == "hold" ? signal(t0)
                                  : ((t1 - t) * signal(t0) + (t - t0) * signal(t1)) * fn;
      }
      ChannelSampling c = detectSampling(x, rate);
      ASSERT_EQ(c.kind, kind) << fn;
      const Eigen::Matrix3Xd y = reinterpolate(x, c);
      EXPECT_EQ(c.interpolant, "spline") << fn << kind;  // a band well inside 12.5 Hz
      EXPECT_GT(static_cast<double>(c.knots), 0.95 * fn * static_cast<double>(n) / rate) << fn << kind;
      const Eigen::Index b = 100, m = n - 200;  // away from the ends
      const double before = (x - truth).middleCols(b, m).cwiseAbs().maxCoeff();
      const double after = (y - truth).middleCols(b, m).cwiseAbs().maxCoeff();
          // Measured: linear 0.10-0.11 -> 0.0024-0.0027 m/s^2; hold 2.2-2.7 ->
      // 0.37-0.44 (the half native interval's delay goes, the uncertainty
      // of the instant within its grid interval stays).
      EXPECT_LT(after, (kind == "linear" ? 0.05 : 0.5) * before) << fn << kind << " " << before << " -> " << after;
    }
  }
  // A native channel is left as it is.
  ChannelSampling native;
  EXPECT_EQ(reinterpolate(truth, native), truth);
  EXPECT_EQ(native.knots, 0u);
}

// The smoother on gait whose accelerometers were interpolated from 25.8 Hz:
// interpolated again from their native samples (the default) the link
// compares like with like. Measured on this 90-s trial: 0.089 deg against
// 0.143 as delivered; as delivered with the angular acceleration given their
// kernel (equalize_bands): 0.087.
TEST(Sampling, InterpolatedAccelerometersKeepTheLinkConsistent) {
  const sim::Simulation s = gait(90.0, 25.8, 0.0, "linear");
  const TrialCheck check = checkTrial(s.trial);
  PipelineOptions again;
  PipelineOptions kernel;
  kernel.reinterpolate = false;
  kernel.equalize_bands = true;
  PipelineOptions delivered;
  delivered.reinterpolate = false;
  const PipelineResult a = estimateJointAngles(s.trial, check, again);
  const PipelineResult k = estimateJointAngles(s.trial, check, kernel);
  const PipelineResult b = estimateJointAngles(s.trial, check, delivered);
  EXPECT_TRUE(a.sampling.sensor1.acc.resampled());
  EXPECT_GT(a.sampling.sensor1.acc.knots, 2000u);
  EXPECT_EQ(b.sampling.sensor1.acc.knots, 0u);
  const auto from = static_cast<std::size_t>(5.0 * s.trial.rate_hz);
  const double with = rmsDeg(a.q_GS1, a.q_GS2, s, from), without = rmsDeg(b.q_GS1, b.q_GS2, s, from);
  const double kern = rmsDeg(k.q_GS1, k.q_GS2, s, from);
  EXPECT_LT(with, 0.8 * without) << with << " " << without;
  EXPECT_LT(kern, 0.8 * without) << kern << " " << without;
  EXPECT_LT(with, 0.25);
  EXPECT_TRUE(b.sampling.sensor1.acc.resampled());  // detected either way
  const Json rep = pipelineReport(s.trial, check, delivered, b);
  EXPECT_EQ(rep["sampling"]["acc1"]["kind"], "linear");
  EXPECT_EQ(pipelineReport(s.trial, check, again, a)["sampling"]["acc1"]["knots"],
            a.sampling.sensor1.acc.knots);
}

/// A randomised good-grade trial whose accelerometers lag their gyros [s].
sim::SimulationOptions laggedOptions(const std::string& motion, double duration,
                                     unsigned long long seed, double lag1_s, double lag2_s) {
  sim::SimulationOptions o = test::simOptions(motion, duration, "good", seed);
  o.vary = true;
  o.acc_lag1_s = lag1_s;
  o.acc_lag2_s = lag2_s;
  return o;
}

// Accelerometers 6 and 14 ms behind their gyros: the link at the smoother's
// estimate finds them (the whole-sample grid of both shifts, parabolas along
// and across the valley of equal shifts on band-limited shifts, rounds of
// compensation and solving again) and the angles are as good as without a
// lag. Before the band-limited shifts, 6 / 14 ms on this seed's 120-s gait
// were found as 4.0 / 12.8 ms (0.16 deg against 0.06 without the lag).
// Measured on this 90-s trial: 6.08 / 14.02 ms; 0.044 deg against 0.047
// without the lag and 1.77 uncompensated.
TEST(Sampling, AccelerometerLagIsFoundAndCompensated) {
  const sim::SimulationOptions o = laggedOptions("gait", 90.0, 3, 0.006, 0.014);
  const sim::Simulation s = sim::simulate(o);
  // The same trial without the lag (the same noise: a lag of a nanosecond).
  sim::SimulationOptions o0 = o;
  o0.acc_lag1_s = o0.acc_lag2_s = 1e-9;
  const sim::Simulation s0 = sim::simulate(o0);
  const TrialCheck check = checkTrial(s.trial);
  PipelineOptions on;
  PipelineOptions off;
  off.estimate_acc_lag = false;
  const PipelineResult a = estimateJointAngles(s.trial, check, on);
  const PipelineResult b = estimateJointAngles(s.trial, check, off);
  const PipelineResult z = estimateJointAngles(s0.trial, checkTrial(s0.trial), on);
  ASSERT_TRUE(a.acc_lag_applied.has_value());
  EXPECT_NEAR(a.acc_lag_applied->first, 0.006, 0.0005);
  EXPECT_NEAR(a.acc_lag_applied->second, 0.014, 0.0005);
  EXPECT_FALSE(z.acc_lag_applied.has_value());
  const auto from = static_cast<std::size_t>(5.0 * s.trial.rate_hz);
  const double with = rmsDeg(a.q_GS1, a.q_GS2, s, from), without = rmsDeg(b.q_GS1, b.q_GS2, s, from);
  const double lag_free = rmsDeg(z.q_GS1, z.q_GS2, s0, from);
  std::printf("lags found %.3f / %.3f ms; error %.3f deg, uncompensated %.3f, lag-free %.3f\n",
              1e3 * a.acc_lag_applied->first, 1e3 * a.acc_lag_applied->second, with, without, lag_free);
  EXPECT_LT(with, 1.5 * lag_free) << with << " " << lag_free;
  EXPECT_LT(with, 0.6 * without) << with << " " << without;
  // Given, the lag is applied as it is and not estimated.
  PipelineOptions given;
  given.acc_lag_s = std::pair<double, double>{0.006, 0.014};
  const PipelineResult g = estimateJointAngles(s.trial, check, given);
  EXPECT_FALSE(g.acc_lag.has_value());
  EXPECT_LT(rmsDeg(g.q_GS1, g.q_GS2, s, from), 0.6 * without);
  // A trial without a lag is solved once, as before.
  const sim::Simulation clean = gait(60.0, 0.0, 0.0, "linear");
  const PipelineResult c = estimateJointAngles(clean.trial, checkTrial(clean.trial), on);
  EXPECT_FALSE(c.acc_lag_applied.has_value());
}

/// A 180-s randomised trial of `motion` and `seed` whose accelerometers lag
/// l1 / l2 [s]: estimated with the defaults, the lags found within tol_s and
/// the angles within 0.3 deg RMS.
PipelineResult expectLagsFound(const std::string& motion, unsigned long long seed, double l1, double l2,
                               double tol_s) {
  const sim::Simulation s = sim::simulate(laggedOptions(motion, 180.0, seed, l1, l2));
  PipelineResult a = estimateJointAngles(s.trial, checkTrial(s.trial), PipelineOptions{});
  EXPECT_TRUE(a.acc_lag_applied.has_value());
  if (!a.acc_lag_applied) return a;
  EXPECT_NEAR(a.acc_lag_applied->first, l1, tol_s);
  EXPECT_NEAR(a.acc_lag_applied->second, l2, tol_s);
  const double e = rmsDeg(a.q_GS1, a.q_GS2, s, static_cast<std::size_t>(5.0 * s.trial.rate_hz));
  std::printf("seed %llu: lags found %.3f / %.3f ms; error %.3f deg\n", seed, 1e3 * a.acc_lag_applied->first,
              1e3 * a.acc_lag_applied->second, e);
  EXPECT_LT(e, 0.3);
  return a;
}

// Both accelerometers of an ergometer rider behind their gyros by about the
// same (3.76 / 5.13 ms): the orientations of a solve that does not model the
// lag absorb part of it, and the link's profile at that solve found -0.3 /
// 3.5 ms (2.3 deg RMS, 0.047 with the true lags given). With the lags
// unknowns of the calibration solve (LaggedLinkCost, the regressor dy/dt in
// the rates' band), a second estimate that disagrees with the profile's, both
// compensated and the one kept at which the link leaves the smaller lag:
// 3.55 / 5.05 ms, 0.10 deg (measured on this trial).
TEST(Sampling, ACommonLagOfBothAccelerometersIsFound) {
  expectLagsFound("cycling", 3, 0.00376, 0.00513, 0.0005);
}

// 11.57 / 5.67 ms that the first solve took up nearly whole: the profile at
// it read 0.79 / 0.78 ms at z 18, under the tenth of a sample it compensates
// from, and the trial left uncompensated at 1.25 deg RMS. The smoother's
// estimate is asked wherever the profile's is significant: 11.69 / 5.73 ms
// after the rounds, 0.075 deg (measured on this trial).
TEST(Sampling, ALagTheFirstSolveTookUpIsFoundBySolvingWithIt) {
  expectLagsFound("cycling", 20, 0.01157, 0.00567, 0.001);
}

// An ergometer whose first solve took up the lags' difference (6.74 / 12.02
// ms): the link at that solve prefers -30 / 0 ms, the edge of the profile's
// grid, also from a start that trusts the link less, and the trial left
// with 13.2 deg RMS and exit 0. Solved again with the lags unknowns of the
// solve, then its rounds: 6.13 / 11.89 ms, 0.099 deg (measured on this
// trial). Where no start leaves the edge the trial is refused
// (EstimatorCli.ALagBeyondTheGridIsRefusedAndSolvedWhenGiven).
TEST(Sampling, ASolveThatTookUpTheLagsIsSolvedWithThemAsUnknowns) {
  const PipelineResult a = expectLagsFound("cycling", 6, 0.00674, 0.01202, 0.001);
  bool warned = false;
  for (const auto& w : a.warnings) warned |= w.find("estimated with the orientations") != std::string::npos;
  EXPECT_TRUE(warned);
}

// An arm whose first solve read 30 / 20 ms for 18.37 / 16.43 ms (both the
// first starts): the solve with the lags as unknowns found 18.12 / 16.40,
// while the profile at it still read the grid's edge, which refused the
// trial while the edge was judged by both. 18.33 / 16.41 ms, 0.035 deg
// (measured on this trial).
TEST(Sampling, LagsNearTheGridsEdgeAreSolvedNotRefused) {
  expectLagsFound("arm", 17, 0.01837, 0.01643, 0.001);
}

}  // namespace
}  // namespace jointkin
