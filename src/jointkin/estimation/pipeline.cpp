#include "jointkin/estimation/pipeline.hpp"
#include "jointkin/pairing/clock_offset.hpp"

#include <chrono>
#include <cmath>

#include "jointkin/error.hpp"
#include "jointkin/io/text_file.hpp"
#include "jointkin/io/trial_summary.hpp"
#include "jointkin/log.hpp"

namespace jointkin {

namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}


}  // namespace

/// What a finished stream filter found, as the pipeline reports it (no
/// orientations: runStreamFilter adds them; filter --online has none).
PipelineResult streamFilterResult(const StreamFilter& sf, const PipelineOptions& opt,
                                  const std::string& source) {
  PipelineResult res;
  res.method = "filter";
  const StreamCalibration& cal = sf.calibration();
  res.r1 = cal.r1;
  res.r2 = cal.r2;
  res.calibration.r1 = cal.r1;
  res.calibration.r2 = cal.r2;
  res.calibration.b1 = cal.acc_bias1;
  res.calibration.b2 = cal.acc_bias2;
  if (cal.smoother) {
    for (const std::string& w : weakBiasWarnings(cal.smoother->weak_bias)) {
      logger().warn("{}: filter calibration: {}", source, w);
    }
    res.calibration_source = opt.r1 ? "given r; biases by the smoother" : "smoother";
    res.calibration_covariance = cal.smoother->covariance;
    res.filter_calibration = cal.smoother;
  } else {
    res.calibration_source = !opt.r1            ? "joint-centre fit"
                             : cal.joint_center ? "given r; biases by the joint-centre fit"
                                                : "given";
  }
  res.joint_center = cal.joint_center;
  res.heading = cal.heading;
  if (opt.estimate_acc_lag) res.acc_lag = cal.acc_lag;
  res.alignment = cal.alignment;
  res.prep = cal.prep;
  res.buffered = cal.buffered;
  res.filter_downweighted = sf.downweighted();
  res.filter_mean_nis = sf.meanNis();
  res.filter_median_nis = sf.medianNis();
  res.filter_link_sigma = cal.link_sigma;
  res.filter_init_sigma2 = cal.init_sigma2;
  res.filter_relock_times = sf.relockTimes();
  return res;
}

/// The filter: the causal stream of stream_filter.hpp over the trial's rows,
/// the same code as `filter --online`.
PipelineResult runStreamFilter(const ImuTrial& trial, const PipelineOptions& opt) {
  const auto t0 = Clock::now();
  const StreamFilterOptions so = opt.streamOptions();
  StreamFilter sf(so, trial.source);
  if (so.calib_s <= 0.0) sf.reserve(trial.size());  // the start-up buffers the whole trial
  std::vector<AngleRow> rows;
  rows.reserve(trial.size());
  for (std::size_t k = 0; k < trial.size(); ++k) {
    const auto c = static_cast<Eigen::Index>(k);
    TrialRow r;
    r.t = trial.t[k];
    r.acc1 = trial.acc1.col(c);
    r.gyr1 = trial.gyr1.col(c);
    r.acc2 = trial.acc2.col(c);
    r.gyr2 = trial.gyr2.col(c);
    r.line = static_cast<long>(k) + 2;
    sf.push(r, rows);
  }
  sf.finish(rows);
  PipelineResult res = streamFilterResult(sf, opt, trial.source);
  const StreamCalibration& cal = sf.calibration();
  res.q_GS1.reserve(rows.size());
  res.q_GS2.reserve(rows.size());
  res.sigma_rel.reserve(rows.size());
  for (const auto& r : rows) {
    res.q_GS1.push_back(r.q_GS1);
    res.q_GS2.push_back(r.q_GS2);
    res.sigma_rel.push_back(r.sigma_rad);
  }
  checkFiniteOrientations(res.q_GS1, "the filter");
  checkFiniteOrientations(res.q_GS2, "the filter");
  if (cal.heading_sigma || cal.heading_samples) {
    // The smoother solve's profile, else one at the filter's orientations.
    res.heading_sigma = cal.heading_sigma ? *cal.heading_sigma
                                          : headingObservability(*cal.heading_samples, res.q_GS1,
                                                                 res.q_GS2, res.calibration);
    // (Judged by estimateRoundsOf, on the estimate its lag rounds end with.)
  }
  res.times.solve = since(t0);
  return res;
}

StreamFilterOptions PipelineOptions::streamOptions() const {
  StreamFilterOptions so = stream;
  so.align_window_s = align_window_s;
  so.min_heading_excitation = min_heading_excitation;
  so.r1 = r1;
  so.r2 = r2;
  if (acc_bias1 && acc_bias2) {
    so.acc_bias1 = *acc_bias1;
    so.acc_bias2 = *acc_bias2;
    so.acc_bias_given = true;
  }
  so.joint_center = joint_center;
  so.derivative = derivative;
  so.filter = filter;
  so.calibration_start_filter = calibration_start_filter;
  so.smoother = smoother;
  return so;
}

StreamFilterOptions PipelineOptions::onlineStreamOptions() const {
  StreamFilterOptions so = streamOptions();
  if (so.calib_s <= 0.0) so.calib_s = 20.0;
  return so;
}

std::vector<Quat> PipelineResult::relative() const {
  std::vector<Quat> out(q_GS1.size());
  for (std::size_t k = 0; k < out.size(); ++k) out[k] = q_GS1[k].conjugate() * q_GS2[k];
  return out;
}

SmootherStart startSmoother(const ImuTrial& trial, const TrialCheck& check,
                           const PipelineOptions& opt, PipelineResult& res) {
  SmootherStart st;
  auto t = Clock::now();
  st.prep = prepareTrial(trial, check.initial, opt.derivative);
  const PreparedTrial& prep = st.prep;
  for (const auto* lp : {&prep.lowpass1, &prep.lowpass2}) {
    logger().info("{}: angular acceleration of sensor {}: {}", trial.source,
                 lp == &prep.lowpass1 ? 1 : 2,
                 lp->cutoff_hz > 0.0 ? "low-pass " + shortNumber(lp->cutoff_hz) + " Hz (" +
                                           lp->rule + ", signal band to " +
                                           shortNumber(lp->band_edge_hz) + " Hz)"
                                     : "no low-pass (" + lp->rule + ")");
    if (!lp->warning.empty()) {
      const std::string w = "sensor " + std::string(lp == &prep.lowpass1 ? "1" : "2") + ": " + lp->warning;
      logger().warn("{}: {}", trial.source, w);
      res.warnings.push_back(w);
    }
  }
  res.times.preprocess = since(t);

  t = Clock::now();
  // Joint centre and accelerometer biases (paper step 1); with given r only
  // the biases are estimated.
  JointCenterOptions jco = opt.joint_center;
  jco.fixed_r1 = opt.r1;
  jco.fixed_r2 = opt.r2;
  const bool given_bias = opt.acc_bias1 && opt.acc_bias2;
  if (given_bias) {
    // The fit sees the specific force less the given biases and fits none.
    ImuTrial unbiased = trial;
    unbiased.acc1.colwise() -= *opt.acc_bias1;
    unbiased.acc2.colwise() -= *opt.acc_bias2;
    jco.acc_bias_sigma = 0.0;
    res.joint_center = estimateJointCenter(unbiased, prep, jco);
    res.joint_center->acc_bias1 = *opt.acc_bias1;
    res.joint_center->acc_bias2 = *opt.acc_bias2;
  } else {
    res.joint_center = estimateJointCenter(trial, prep, jco);
  }
  res.r1 = res.joint_center->r1;
  res.r2 = res.joint_center->r2;
  for (const auto& w : res.joint_center->warnings) {
    logger().warn("{}: joint centre: {}", trial.source, w);
  }
  // After the fit: a trial without motion is told so ("not enough excitation").
  res.heading = headingExcitation(trial, prep);
  checkHeadingExcitation(*res.heading, opt.min_heading_excitation);
  res.times.joint_center = since(t);

  t = Clock::now();
  st.in = makeLinkInputs(trial, prep, res.r1, res.r2, res.joint_center->acc_bias1,
                         res.joint_center->acc_bias2);
  SmootherSeed seed =
      seedSmoother(trial, st.in, check.initial, prep, opt.filter, opt.align_window_s);
  res.alignment = seed.alignment;
  res.filter_mean_nis = seed.forward_mean_nis;
  res.filter_median_nis = seed.forward_median_nis;
  res.filter_downweighted = seed.forward_downweighted;
  st.q_GS1 = std::move(seed.q_GS1);
  st.q_GS2 = std::move(seed.q_GS2);
  res.times.initialise = since(t);
  return st;
}

namespace {

/// The options with the accelerometers' sampling (model/sampling.hpp)
/// told to the angular acceleration, and what was found logged.
PipelineOptions withSampling(const ImuTrial& trial, const TrialSampling& s, PipelineOptions o) {
  for (int i = 1; i <= 2; ++i) {
    const SensorSampling& ss = i == 1 ? s.sensor1 : s.sensor2;
    for (const auto& [name, c] : {std::pair{"accelerometer", &ss.acc}, std::pair{"gyro", &ss.gyr}}) {
      if (c->resampled()) {
        logger().info("{}: sensor {}'s {}: resampled from about {} Hz ({} interpolation)",
                      trial.source, i, name, shortNumber(c->native_hz), c->kind);
      }
    }
  }
  // The lag with the calibration in the smoother's solve (LaggedLinkCost),
  // not on resampled channels: their interpolation's kernel is no lag
  // (estimateRoundsOf leaves them uncompensated too).
  o.smoother.estimate_acc_lag = o.joint_acc_lag && o.estimate_acc_lag && !s.any();
  if (o.equalize_bands) {
    o.derivative.acc1 = s.sensor1.acc;
    o.derivative.acc2 = s.sensor2.acc;
  }
  return o;
}

PipelineResult estimateOnce(const ImuTrial& trial, const TrialCheck& check,
                            const TrialSampling& sampling, const PipelineOptions& opt_in);

/// estimateOnce; when the smoother does not converge from the filter's
/// start, again from a start filter that trusts the link less
/// (retryTrustingTheLinkLess, up to kRetrySolves times: a jog whose
/// sensor-1 accelerometer lags 12 ms converged only from the second retry,
/// simulate jog --vary --seed 1 --duration 180 --acc-lag 12.25,0.31). A
/// link the data contradict for a while (an accelerometer 12 ms behind its
/// gyro, heel strikes on an unfiltered shank) can lock the start filter far
/// off: the calibration solve then began at 1e12 in cost and stopped after
/// 100 iterations (simulate gait --vary --acc-lag 12 --duration 180, seeds 1
/// and 5 of 8; from the less trusting start 0.22 / 0.05 deg, the six that
/// converged unchanged). Only a failed solve is retried: converged ones stay
/// as they were.
PipelineResult estimateOnceOrRetry(const ImuTrial& trial, const TrialCheck& check,
                                   const TrialSampling& sampling, const PipelineOptions& opt) {
  PipelineOptions o = opt;
  std::string w;
  for (int retry = 0;; ++retry) {
    try {
      PipelineResult res = estimateOnce(trial, check, sampling, o);
      if (!w.empty()) res.warnings.push_back(w);
      return res;
    } catch (const EstimationError& e) {
      // (The offline filter's calibration solve retries on its own:
      // calibrateBySmoother.)
      if (o.method != "smooth" ||
          !retryTrustingTheLinkLess(trial, e, retry, o.filter, "the smoother", w)) {
        throw;
      }
      logger().warn("{}: {}", trial.source, w);
    }
  }
}

}  // namespace

namespace {
/// estimateOnce, and the accelerometer-lag rounds after it.
PipelineResult estimateRounds(const ImuTrial& trial, const TrialCheck& check,
                              const PipelineOptions& opt);
}  // namespace

PipelineResult estimateJointAngles(const ImuTrial& input, const TrialCheck& check,
                                   const PipelineOptions& opt) {
  if (opt.method != "smooth" && opt.method != "filter") {
    throw InputError("method", 0, 0, "unknown method '" + opt.method + "'");
  }
  for (const auto* r : {&opt.r1, &opt.r2}) {
    // r runs from the joint centre to the sensor on the segment's surface:
    // never (nearly) zero. A given zero made the link compare the sensors'
    // accelerations as if both sat at the centre (29 deg RMS error).
    if (*r && (*r)->norm() < kMinGivenR) {
      throw InputError::badSetting(
          Setting::JointCenterVectors,
          std::string(r == &opt.r1 ? "r1" : "r2") + " of " + shortNumber(1e3 * (*r)->norm()) +
              " mm puts the sensor at the joint centre; r runs from the joint centre to the "
              "sensor (typically 5-30 cm): give the measured vector, or leave both out (estimated)");
    }
  }
  checkSaturation(check);
  // One-sample spikes (a glitch, an impact beyond the others) the trial
  // check found are replaced before anything is fitted (its warnings say so).
  const std::optional<ImuTrial> despiked = withoutSpikes(input, check);
  // The run's own profile, unless an outer run (a chain's pairs) keeps one.
  StageProfile own;
  StageProfile* const outer = currentProfile();
  const ProfileScope scope(outer ? outer : &own);
  PipelineResult res = estimateRounds(despiked ? *despiked : input, check, opt);
  res.profile = outer ? *outer : own;
  return res;
}

namespace {

PipelineResult estimateRoundsOf(const ImuTrial& trial, const TrialCheck& check,
                                const TrialSampling& sampling, const PipelineOptions& opt);

PipelineResult estimateRounds(const ImuTrial& trial, const TrialCheck& check,
                              const PipelineOptions& opt) {
  // Of the trial as read (the shifts below interpolate its accelerometers).
  TrialSampling sampling = detectSampling(trial);
  if (opt.reinterpolate && sampling.any()) {
    ImuTrial again = reinterpolate(trial, sampling);
    PipelineOptions o = opt;
    o.reinterpolate = false;
    return estimateRoundsOf(again, check, sampling, o);
  }
  return estimateRoundsOf(trial, check, sampling, opt);
}

/// Does the link fit the data at all (filter.hpp checkLinkConsistency)?
/// Asked of the last solve: the first of a jog whose accelerometers lag
/// 12 ms started from a filter locked off (median NIS 7e3), its lag rounds
/// then gave 0.08 deg. The offline filter's own link sigma follows its
/// calibration (a gyro in the wrong unit made r 1 m long and the lever
/// noise larger: median 105-140 in the filter, 1.9e3-3.7e3 in its
/// calibration solve's start filter).
void checkLinkFits(const ImuTrial& trial, const PipelineResult& res, const PipelineOptions& opt) {
  const bool given = opt.r1.has_value() || opt.acc_bias1.has_value();
  if (res.method == "filter") {
    if (res.filter_calibration) {
      checkLinkConsistency(res.filter_calibration->seed_median_nis, "the filter's calibration solve",
                           given);
    }
    const std::string w = checkLinkConsistency(res.filter_median_nis, "the filter", given,
                                               res.filter_relock_times.size(), trial.duration());
    if (!w.empty()) logger().warn("{}: {}", trial.source, w);
  } else {
    const std::string w = checkLinkConsistency(res.filter_median_nis, "the smoother's start filter", given);
    if (!w.empty()) logger().warn("{}: {}", trial.source, w);
  }
}

/// The checks of the estimate a trial ends with: its heading (refused or
/// warned, heading_observability.hpp) and the link's fit. The heading is
/// judged here, after the accelerometer-lag rounds, not on the first
/// solve: a lag can lock that solve's start off and flatten its profile,
/// which refused a trial solved once compensated (simulate jog --vary
/// --seed 3 --duration 180 --acc-lag 3.76,5.13, filter: refused; 0.106 deg
/// after the rounds).
void checkEstimate(const ImuTrial& trial, const PipelineResult& res, const PipelineOptions& opt) {
  if (res.heading_sigma) {
    const std::string w = checkHeadingObservability(*res.heading_sigma, opt.max_heading_sigma_deg);
    if (!w.empty()) {
      logger().warn("{}: {}: {}", trial.source, opt.method == "smooth" ? "smoother" : "filter", w);
    }
  }
  checkLinkFits(trial, res, opt);
}

/// The refusal of a trial whose link prefers accelerometer shifts beyond the
/// lag profile's grid from every start tried; a link that fits nowhere is
/// refused as such first (its advice names the likelier cause: a gyro read
/// in deg/s also reads as shifts beyond the grid).
[[noreturn]] void refuseLagBeyondTheGrid(const ImuTrial& trial, const PipelineResult& res,
                                         const PipelineOptions& opt, double edge) {
  checkLinkFits(trial, res, opt);
  const AccelerometerLag& l = *res.acc_lag;
  const std::string drift = clockDriftHint(trial);
  throw EstimationError(
      "the link prefers accelerometer shifts beyond +-" + shortNumber(1e3 * edge) + " ms (" +
          shortNumber(1e3 * l.lag1_s) + " / " + shortNumber(1e3 * l.lag2_s) +
          " ms, z " + shortNumber(l.z1) +
          ") from every start tried: the estimate cannot be trusted; " +
          (drift.empty() ? std::string("accelerometers sampled far from their gyros, or the two "
                                       "sensors not on one clock? Give the lags if they are known "
                                       "(acc_lag_s)")
                         : drift),
      Setting::AccLag);
}

PipelineResult estimateRoundsOf(const ImuTrial& trial, const TrialCheck& check,
                                const TrialSampling& sampling, const PipelineOptions& opt) {
  if (opt.acc_lag_s) {
    // Given: applied, not estimated.
    PipelineOptions o = opt;
    o.estimate_acc_lag = false;
    PipelineResult res = estimateOnceOrRetry(
        shiftAccelerometers(trial, opt.acc_lag_s->first, opt.acc_lag_s->second), check, sampling, o);
    res.acc_lag_applied = *opt.acc_lag_s;
    checkEstimate(trial, res, opt);
    return res;
  }
  PipelineResult res = estimateOnceOrRetry(trial, check, sampling, opt);
  const double edge = (kLagReach - 0.5) * trial.dt();
  // A significant best shift beyond the grid by the profile's estimate; or,
  // where the lags were estimated with the orientations, that estimate
  // beyond it, whatever its z (no estimate there: a gyro read in deg/s gave
  // -42 ms at z -14). (Not the profile's beside it: at a solve that models
  // the lags it can still read the edge, 30 / 20 ms where the solve found
  // 18.12 / 16.40 for 18.37 / 16.43; simulate arm --vary --seed 17
  // --duration 180 --acc-lag 18.37,16.43.)
  const auto atEdge = [&](const PipelineResult& r) {
    if (!r.acc_lag) return false;
    const AccelerometerLag& l = *r.acc_lag;
    const auto beyond = [&](double a, double b) { return std::abs(a) > edge || std::abs(b) > edge; };
    if (l.jointly) return beyond(l.lag1_s, l.lag2_s);
    return l.z1 >= kHeadingMinZ && beyond(l.lag1_s, l.lag2_s);
  };
  PipelineOptions cur = opt;
  std::string edge_warning;
  const bool lag_rounds = opt.estimate_acc_lag && !res.sampling.any();
  if (lag_rounds && atEdge(res)) {
    // The link prefers a shift beyond the grid by far: the solve converged
    // off the truth. Solved again, kept from the first start whose lags are
    // inside the grid:
    // - trusting the link 2.5 times less (a start filter that locked off:
    //   simulate gait --seed 3 --duration 180 --acc-lag 0,12, 55 deg RMS
    //   with exit 0, the "lags" -20 / 2 ms; so 0.11 deg, then the rounds
    //   0.073). The offline filter's calibration solve likewise (its start
    //   filter alone: the filter pass keeps its link sigma): the same trial
    //   3.98 deg with exit 0, now 0.07;
    // - with the lags unknowns of the solve (an ergometer's solve that took
    //   up the lags' difference: simulate cycling --vary --seed 6 --duration
    //   180 --acc-lag 6.74,12.02, 13.2 deg RMS with exit 0 and "lags" -30 /
    //   0 ms from both starts above; so 3.3 / 11.2 ms, then the rounds 0.10
    //   deg).
    // Not conditional on clockDriftHint: on that ergometer it read the
    // joint centre's offset as -22.5 ms at 30 s and +16.4 ms at 150 s.
    std::vector<std::pair<PipelineOptions, std::string>> starts(2, {opt, ""});
    if (opt.method == "smooth") {
      starts[0].second = trustTheLinkLess(starts[0].first.filter);
    } else {
      starts[0].first.calibration_start_filter = opt.filter;
      starts[0].second = trustTheLinkLess(*starts[0].first.calibration_start_filter);
    }
    starts[1].first.joint_acc_lag = true;
    starts[1].second = "solved again with the lags estimated with the orientations";
    for (auto& [o, clause] : starts) {
      try {
        PipelineResult again = estimateOnceOrRetry(trial, check, sampling, o);
        if (atEdge(again)) continue;
        const std::string w = "the link preferred accelerometer shifts beyond +-" +
                              shortNumber(1e3 * edge) + " ms (" +
                              shortNumber(1e3 * res.acc_lag->lag1_s) + " / " +
                              shortNumber(1e3 * res.acc_lag->lag2_s) + " ms): " + clause;
        logger().warn("{}: {}", trial.source, w);
        res = std::move(again);
        res.warnings.push_back(w);
        edge_warning = w;
        cur = o;
        break;
      } catch (const EstimationError&) {
      }
    }
    if (edge_warning.empty()) refuseLagBeyondTheGrid(trial, res, opt, edge);
  }
  // The link's estimate of the lags; where significant, compensated and
  // solved again from the raw trial with the lags found so far (each round
  // starts from a less distorted estimate: 12 ms found as 9, then 12).
  std::pair<double, double> total{0.0, 0.0};
  const auto solveShifted = [&](std::pair<double, double> t) {
    PipelineResult r =
        estimateOnceOrRetry(shiftAccelerometers(trial, t.first, t.second), check, sampling, cur);
    if (!edge_warning.empty()) r.warnings.insert(r.warnings.begin(), edge_warning);
    r.acc_lag_applied = t;
    return r;
  };
  // What the link at a result's estimate leaves of the lag (the profile's
  // estimate): the larger of the two [s].
  const auto left = [](const PipelineResult& r) {
    if (!r.acc_lag) return std::numeric_limits<double>::infinity();
    const AccelerometerLag& x = *r.acc_lag;
    return x.jointly ? std::max(std::abs(x.profile_lag1_s), std::abs(x.profile_lag2_s))
                     : std::max(std::abs(x.lag1_s), std::abs(x.lag2_s));
  };
  for (int round = 0; round < kLagRounds && res.acc_lag && lag_rounds; ++round) {
    // The first round needs a significant drop (z >= 3) and a tenth of a
    // sample; later rounds refine what it found down to a hundredth (a
    // jog's impacts: 12.10 / 0.42 ms for 12.25 / 0.31, a fiftieth's stop,
    // gave 0.130 deg, the true lags 0.055, and the residual estimate was
    // 0.149 / -0.106 ms; simulate jog --vary --seed 1 --acc-lag 12.25,0.31). On 40
    // lag-free randomised trials (eight families, 180 s) the lag found was
    // within 0.04 sample (0.37 ms), z up to 4.4; a quarter sample let 2.6 ms
    // on one sensor of a pendulum through: 4.6 deg RMS, 0.14 compensated
    // (simulate pendulum --vary --seed 4 --acc-lag 0.02,2.6).
    const AccelerometerLag& l = *res.acc_lag;
    const double least = (round == 0 ? 0.1 : 0.01) * trial.dt();
    // Resampled channels carry their interpolation's kernel, which the
    // shifts see as well (cycling from 25 / 50 Hz: "lags" of 20 ms, the
    // grid's edge, and 0.09 -> 0.18 deg when compensated); a best shift at
    // the edge of the grid is no estimate either.
    // Later rounds of the smoother's estimate: one that the link at the
    // estimate contradicts (z below 0: it fits worse shifted by it than not)
    // is no refinement (a gait's thigh walked -0.4 ms a round from the truth
    // so, z -13 to -16: simulate gait --vary --seed 4 --acc-lag 0.02,2.6).
    const auto significant = [&](const AccelerometerLag& x) {
      return std::abs(x.lag1_s) <= edge && std::abs(x.lag2_s) <= edge &&
             (round > 0 ? !x.jointly || x.z1 >= 0.0 : x.z1 >= kHeadingMinZ);
    };
    const auto large = [&](const AccelerometerLag& x) {
      return std::abs(x.lag1_s) >= least || std::abs(x.lag2_s) >= least;
    };
    const auto usable = [&](const AccelerometerLag& x) { return significant(x) && large(x); };
    // The first round asks the smoother's estimate wherever the profile's is
    // significant, however small: a solve that takes up a common lag leaves
    // the profile little of it (11.57 / 5.67 ms on an ergometer read as
    // 0.79 / 0.78 ms at z 18: 1.25 deg RMS uncompensated, 0.059 with the
    // true lags; simulate cycling --vary --seed 20 --duration 180 --acc-lag
    // 11.57,5.67).
    const bool ask_solve = round == 0 && !l.jointly && significant(l);
    if (!(usable(l) || ask_solve)) break;
    const std::pair<double, double> by_profile{total.first + l.lag1_s, total.second + l.lag2_s};
    if (ask_solve) {
      // A second estimate: the smoother's, the lags unknowns of its
      // calibration solve (LaggedLinkCost), whose orientations follow the
      // lag. The profile at a solve without them finds what such a solve's
      // orientations did not take up: on an ergometer (both segments
      // turning about one axis) that solve takes up a common lag, and the
      // profile found 7.6 / 7.1 ms as -4.4 / 1.5 (2.3 deg RMS; simulate
      // cycling --vary --seed 2 --acc-lag 7.62,7.14); on a gait the
      // smoother's orientations take up the thigh's lag, which its own
      // estimate then barely sees (3.8 ms found as -0.2, the profile 3.7;
      // simulate gait --vary --seed 3 --acc-lag 3.76,5.13). Where the two
      // disagree, both are compensated and solved; kept: the result whose
      // own estimate (the profile's) leaves the smaller lag, and the later
      // rounds refine by the same estimate as the first. Only on trials where a lag is
      // found: with the lags unknowns, the lag-free randomised cycling's
      // solves settled elsewhere along the directions a near-hinge motion
      // leaves flat (0.064 -> 0.139 deg on seed 5, lags found 0.04 ms).
      PipelineOptions oj = cur;
      oj.joint_acc_lag = true;
      std::optional<AccelerometerLag> joint;
      try {
        joint = estimateOnceOrRetry(trial, check, sampling, oj).acc_lag;
      } catch (const EstimationError&) {
      }
      if (joint && joint->jointly && usable(*joint)) {
        const std::pair<double, double> by_solve{joint->lag1_s, joint->lag2_s};
        if (std::abs(joint->lag1_s - l.lag1_s) >= least || std::abs(joint->lag2_s - l.lag2_s) >= least) {
          logger().info("{}: accelerometers behind their gyros by {} / {} ms (the link at the "
                        "estimate) or {} / {} ms (estimated with the orientations): {}",
                        trial.source, shortNumber(1e3 * by_profile.first),
                        shortNumber(1e3 * by_profile.second), shortNumber(1e3 * by_solve.first),
                        shortNumber(1e3 * by_solve.second),
                        large(l) ? "both compensated and solved" : "the second compensated and solved");
          // (The profile's lags too small to compensate: the result as it is.
          // l refers into res: read before res is replaced.)
          const bool profile_large = large(l);
          PipelineResult a = profile_large ? solveShifted(by_profile) : std::move(res);
          cur.joint_acc_lag = true;
          PipelineResult b = solveShifted(by_solve);
          const bool take_b = left(b) < left(a);
          cur.joint_acc_lag = take_b;
          total = take_b ? by_solve : profile_large ? by_profile : total;
          res = take_b ? std::move(b) : std::move(a);
          if (!take_b && !profile_large) break;
          continue;
        }
        // Agreeing: the smoother's, and its rounds (a profile's rounds on
        // an ergometer approached 12.25 ms by 0.4, then 0.2 ms and stopped
        // at 11.6: 0.27 deg for the filter, simulate cycling --vary --seed 1
        // --acc-lag 12.25,0.31).
        cur.joint_acc_lag = true;
        total = by_solve;
        logger().info("{}: accelerometers behind their gyros by {} / {} ms: compensated, solved again",
                      trial.source, shortNumber(1e3 * total.first), shortNumber(1e3 * total.second));
        res = solveShifted(total);
        continue;
      }
      if (!large(l)) break;
    }
    total = by_profile;
    logger().info("{}: accelerometers behind their gyros by {} / {} ms: compensated, solved again",
                  trial.source, shortNumber(1e3 * total.first), shortNumber(1e3 * total.second));
    res = solveShifted(total);
  }
  // Rounds that ended at the edge (the compensated solve converged off the
  // truth again): no answer to trust.
  if (lag_rounds && atEdge(res)) refuseLagBeyondTheGrid(trial, res, opt, edge);
  checkEstimate(trial, res, opt);
  return res;
}

}  // namespace

namespace {

PipelineResult estimateOnce(const ImuTrial& trial, const TrialCheck& check,
                            const TrialSampling& sampling, const PipelineOptions& opt_in) {
  const PipelineOptions opt = withSampling(trial, sampling, opt_in);
  if (opt.method == "filter") {
    PipelineResult res = runStreamFilter(trial, opt);
    res.sampling = sampling;
    return res;
  }
  PipelineResult res;
  res.sampling = sampling;
  res.method = opt.method;
  SmootherStart st = startSmoother(trial, check, opt, res);
  PreparedTrial& prep = st.prep;
  auto t = Clock::now();
  SmootherOptions so = opt.smoother;
  so.fix_r = so.fix_r || (opt.r1 && opt.r2);
  so.fix_bias = so.fix_bias || (opt.acc_bias1 && opt.acc_bias2);
  ChainInputs chain = chainFromLink(std::move(st.in));
  if (res.joint_center->hinge) chain.joints[0].hinge_direction = res.joint_center->weakest_direction;
  if (so.estimate_acc_lag) setAccelerometerRates(chain, trial, prep);
  std::vector<std::vector<Quat>> start(2);
  start[0] = std::move(st.q_GS1);
  start[1] = std::move(st.q_GS2);
  SmootherResult sm = runSmootherWindowed(chain, {prep.gyr_noise1, prep.gyr_noise2}, start, so);
  start.clear();
  checkFiniteOrientations(sm.q_GS[0], "the smoother");
  checkFiniteOrientations(sm.q_GS[1], "the smoother");
  res.times.solve = since(t);
  for (const std::string& w : weakBiasWarnings(sm.weak_bias)) {
    logger().warn("{}: smoother: {}", trial.source, w);
  }
  if (!sm.converged) {
    logger().warn("smoother: {} after {} iterations ({})", sm.termination, sm.iterations,
                 sm.message);
  }
  res.q_GS1 = std::move(sm.q_GS[0]);
  res.q_GS2 = std::move(sm.q_GS[1]);
  res.calibration = jointCalibration(sm.calibration, 0, chain.joints[0]);
  res.calibration_covariance = sm.calibration_covariance;
  res.calibration_source = sm.calibrated ? "smoother" : "joint-centre fit";
  res.r1 = res.calibration.r1;
  res.r2 = res.calibration.r2;
  {
    // The heading's sigma at the estimate (heading_observability.hpp).
    const auto th = Clock::now();
    const HeadingSamples hs = headingSamples(trial.acc1, prep.gyr1, prep.dgyr1, trial.acc2,
                                             prep.gyr2, prep.dgyr2, trial.dt());
    res.heading_sigma = headingObservability(hs, res.q_GS1, res.q_GS2, res.calibration);
    logger().info("{}: relative heading: 1-sigma {} deg, profile_min_z {} ({:.3f} s)", trial.source,
                  shortNumber(res.heading_sigma->sigma_deg), shortNumber(res.heading_sigma->profile_min_z),
                  since(th));
    // (Judged by estimateRoundsOf, on the estimate its lag rounds end with.)
    if (opt.estimate_acc_lag) {
      const auto tl = Clock::now();
      res.acc_lag = estimateAccelerometerLag(hs, res.q_GS1, res.q_GS2, res.calibration,
                                             sm.acc_lag_s);
      logger().info("{}: accelerometer lag behind the gyro: sensor 1 {} ms, sensor 2 {} ms (z {}, "
                    "{:.3f} s)",
                    trial.source, shortNumber(1e3 * res.acc_lag->lag1_s),
                    shortNumber(1e3 * res.acc_lag->lag2_s), shortNumber(res.acc_lag->z1), since(tl));
    }
  }
  sm.q_GS.clear();
  res.smoother = std::move(sm);
  // Keep the scalars of the preparation only.
  prep.gyr1.resize(3, 0);
  prep.gyr2.resize(3, 0);
  prep.dgyr1.resize(3, 0);
  prep.dgyr2.resize(3, 0);
  prep.dgyr_err1.resize(3, 0);
  prep.dgyr_err2.resize(3, 0);
  res.prep = std::move(prep);
  return res;
}

}  // namespace

/// Per joint: the 1-sigma of each direction of (b_parent, b_child) from the
/// link, strongest first, and how many of the weakest were held (one joint:
/// the object itself).
static Json weakBiasJson(const std::vector<WeakBiasAnalysis>& weak) {
  Json wb = Json::array();
  for (const WeakBiasAnalysis& w : weak) {
    Json o = Json::object();
    o["sigma_m_s2"] = std::vector<double>(w.sigma.data(), w.sigma.data() + 6);
    o["offset_deg_per_0.1_m_s2"] = std::vector<double>(w.offset_deg.data(), w.offset_deg.data() + 6);
    o["held"] = w.held;
    // The held directions themselves, [b_parent; b_child] (sensor frames).
    Json held = Json::array();
    for (int i = 6 - w.held; i < 6; ++i) {
      const Vec6 d = w.directions.col(i);
      held.push_back(std::vector<double>(d.data(), d.data() + 6));
    }
    o["held_directions"] = std::move(held);
    wb.push_back(std::move(o));
  }
  return weak.size() == 1 ? wb[0] : wb;
}

Json smootherJson(const SmootherResult& s, const SmootherOptions& opt, double trial_rate_hz) {
  Json sv = Json::object();
  sv["iterations"] = s.iterations;
  sv["initial_cost"] = s.initial_cost;
  sv["final_cost"] = s.final_cost;
  sv["termination"] = s.termination;
  sv["converged"] = s.converged;
  sv["message"] = s.message;
  if (s.link_sigma.size() == 1 && s.gyr_sigma.size() == 2) {
    sv["link_sigma_m_s2"] = s.link_sigma[0];
    sv["gyr_sigma1_rad_s"] = s.gyr_sigma[0];
    sv["gyr_sigma2_rad_s"] = s.gyr_sigma[1];
  } else {
    sv["link_sigma_m_s2"] = s.link_sigma;  // per joint
    sv["gyr_sigma_rad_s"] = s.gyr_sigma;   // per sensor
  }
  sv["loss"] = opt.loss;
  sv["loss_scale_sigma"] = opt.loss_scale;
  sv["outliers"] = s.outliers;
  sv["windows"] = s.windows;
  sv["solved_rate_hz"] = s.solved_rate_hz > 0.0 ? s.solved_rate_hz : trial_rate_hz;
  if (s.calibrated) {
    sv["calibration_rate_hz"] = s.calibration_rate_hz > 0.0 ? s.calibration_rate_hz : trial_rate_hz;
    sv["calibration_iterations"] = s.calibration_iterations;
  }
  if (!s.weak_bias.empty()) sv["bias_directions"] = weakBiasJson(s.weak_bias);
  sv["last_angle_change_deg"] = s.last_angle_change_deg;
  sv["time_setup_s"] = s.time_setup_s;
  sv["time_ceres_s"] = s.time_solve_s;
  sv["time_linear_solver_s"] = s.time_linear_solver_s;
  sv["time_jacobian_s"] = s.time_jacobian_s;
  sv["time_preprocessor_s"] = s.time_preprocessor_s;
  return sv;
}

Json headingExcitationJson(const HeadingExcitation& h, double min_needed, const char* key1,
                           const char* key2) {
  Json v = Json::object();
  v[key1] = h.sensor1;
  v[key2] = h.sensor2;
  v["min_needed"] = min_needed;
  return v;
}

Json headingObservabilityJson(const HeadingObservability& h, double max_sigma_deg) {
  Json v = Json::object();
  auto finite = [](double x) { return std::isfinite(x) ? Json(x) : Json(nullptr); };
  v["sigma_deg"] = finite(h.sigma_deg);
  v["offset_deg"] = finite(h.offset_deg);
  v["profile_min_ratio"] = finite(h.profile_min_ratio);
  v["profile_min_z"] = finite(h.profile_min_z);
  v["max_sigma_deg"] = max_sigma_deg;
  v["samples"] = h.samples;
  v["blocks"] = h.blocks;
  return v;
}

Json stageTimesJson(const StageTimes& t) {
  Json v = Json::object();
  v["read"] = t.read;
  v["preprocess"] = t.preprocess;
  v["joint_center"] = t.joint_center;
  v["initialise"] = t.initialise;
  v["solve"] = t.solve;
  v["write"] = t.write;
  v["total"] = t.read + t.preprocess + t.joint_center + t.initialise + t.solve + t.write;
  return v;
}

Json profileJson(const StageProfile& p) {
  Json v = Json::array();
  for (const StageTime& s : p.stages()) {
    Json e = Json::object();
    e["stage"] = s.stage;
    e["seconds"] = s.seconds;
    e["calls"] = s.calls;
    e["peak_rss_mb"] = s.peak_rss_mb;
    v.push_back(std::move(e));
  }
  return v;
}

Json pipelineReport(const ImuTrial& trial, const TrialCheck& check,
                           const PipelineOptions& opt, const PipelineResult& r) {
  using Value = Json;
  Value v = Value::object();
  v["method"] = r.method;
  v["input"] = trial.source;
  v["version"] = JOINTKIN_VERSION;
  v["samples"] = trial.size();
  v["rate_hz"] = trial.rate_hz;
  v["duration_s"] = trial.duration() + trial.dt();
  v["r1"] = r.r1;
  v["r2"] = r.r2;
  v["r_source"] = opt.r1 ? "given" : "estimated";
  v["acc_bias_source"] = opt.acc_bias1 ? "given" : "estimated";
  if (r.method == "filter") v["buffered_samples"] = r.buffered;
  if (r.joint_center) v["joint_center"] = jointCenterJson(*r.joint_center);
  if (r.heading) v["heading_excitation"] = headingExcitationJson(*r.heading, opt.min_heading_excitation);
  if (r.heading_sigma && r.heading_sigma->computed()) {
    v["heading_observability"] = headingObservabilityJson(*r.heading_sigma, opt.max_heading_sigma_deg);
  }
  // Channels resampled from a native rate (model/sampling.hpp).
  if (r.sampling.any()) v["sampling"] = samplingJson(r.sampling);
  if (r.acc_lag || r.acc_lag_applied) {
    // Each accelerometer behind its gyro: what was compensated (given or
    // estimated) and what the last solve still found.
    Value& al = v["acc_lag"];
    const auto applied = r.acc_lag_applied.value_or(std::pair<double, double>{0.0, 0.0});
    al["compensated_s"] = std::vector<double>{applied.first, applied.second};
    al["source"] = !r.acc_lag_applied ? "none" : opt.acc_lag_s ? "given" : "estimated";
    if (r.acc_lag) {
      al["residual_s"] = std::vector<double>{r.acc_lag->lag1_s, r.acc_lag->lag2_s};
      al["z"] = r.acc_lag->z1;
      // Whose estimate that is: the smoother's, the lags unknowns of its
      // solve, or the link's profile at a solve without them (step 2).
      al["estimate"] = r.acc_lag->jointly ? "smoother" : "profile";
    }
  }
  // The top-level r sigmas (after "calibration"), added once its reference
  // is no longer held: an insertion into v may move its members.
  Value top_sigmas = Value::object();
  {
    Value& c = v["calibration"];
    c["source"] = r.calibration_source;
    c["r1"] = r.calibration.r1;
    c["r2"] = r.calibration.r2;
    c["acc_bias1"] = r.calibration.b1;
    c["acc_bias2"] = r.calibration.b2;
    const Eigen::MatrixXd& C = r.calibration_covariance;
    if (C.rows() == 12 && C.cols() == 12) {
      const Eigen::VectorXd sd = C.diagonal().cwiseMax(0.0).cwiseSqrt();
      const char* names[4] = {"r1_sigma_m", "r2_sigma_m", "acc_bias1_sigma_m_s2",
                              "acc_bias2_sigma_m_s2"};
      for (int i = 0; i < 4; ++i) {
        c[names[i]] = Vec3(sd.segment<3>(3 * i));
        if (i < 2) top_sigmas[names[i]] = Vec3(sd.segment<3>(3 * i));
      }
    }
    if (r.filter_calibration) {
      const SmootherCalibration& fc = *r.filter_calibration;
      Json& sc = c["smoother_solve"];
      sc["rate_hz"] = fc.rate_hz;
      sc["iterations"] = fc.iterations;
      sc["converged"] = fc.converged;
      if (!fc.weak_bias.empty()) sc["bias_directions"] = weakBiasJson(fc.weak_bias);
    }
    if (r.joint_center && r.joint_center->hinge) {
      c["hinge"] = true;
      c["note"] = fmt::format(
          "near-hinge motion: r's component along the joint axis is barely observable (not at "
          "all on an exact hinge) and is kept near the joint-centre fit's (the point on the "
          "axis closest to the sensors) by a prior of {:g} cm; along it, its sigma is mostly "
          "that prior's, not the data's",
          100.0 * opt.smoother.hinge_sigma);
    }
  }
  for (auto& [key, value] : top_sigmas.items()) v[key] = value;
  Value& pre = v["preprocess"];
  pre["still_start"] = r.prep.from_still;
  pre["gyr_bias1"] = r.prep.gyr_bias1;
  pre["gyr_bias2"] = r.prep.gyr_bias2;
  if (r.prep.from_still) {
    pre["gyr_bias_sigma1"] = r.prep.gyr_bias_sigma1;
    pre["gyr_bias_sigma2"] = r.prep.gyr_bias_sigma2;
  }
  pre["gyr_noise1"] = r.prep.gyr_noise1;
  pre["gyr_noise2"] = r.prep.gyr_noise2;
  pre["acc_noise1"] = r.prep.acc_noise1;
  pre["acc_noise2"] = r.prep.acc_noise2;
  for (int i = 1; i <= 2; ++i) {
    const LowpassChoice& lp = i == 1 ? r.prep.lowpass1 : r.prep.lowpass2;
    Value& l = pre[i == 1 ? "dgyr_lowpass1" : "dgyr_lowpass2"];
    l["cutoff_hz"] = lp.cutoff_hz;
    l["rule"] = lp.rule;
    l["signal_band_hz"] = lp.band_edge_hz;
    l["noise_floor_rad2_s2_hz"] = lp.noise_floor;
  }
  Value& al = v["initial_alignment"];
  if (r.alignment) {
    al["source"] = "alignment";
    al["window_start_s"] = trial.t[std::min(r.alignment->first_sample, trial.size() - 1)];
    al["window_end_s"] = trial.t[std::min(r.alignment->last_sample, trial.size() - 1)];
    al["link_residual_rms_m_s2"] = r.alignment->residual_rms;
  } else {
    al["source"] = "smoother";  // the filter started from its calibration solve's orientations
  }
  Value& f = v["filter"];
  f["link_sigma_m_s2"] = opt.filter.link_sigma;
  if (r.method == "filter") f["link_sigma_used_m_s2"] = r.filter_link_sigma;
  f["huber_k"] = opt.filter.huber_k;
  f["init_sigma1_rad"] = opt.filter.init_sigma1;
  // The value used: smaller when the filter started from a smoother solve.
  f["init_sigma2_rad"] = r.filter_init_sigma2 > 0.0 ? r.filter_init_sigma2 : opt.filter.init_sigma2;
  f["mean_nis"] = r.filter_mean_nis;
  f["median_nis"] = r.filter_median_nis;
  if (r.filter_calibration) f["calibration_median_nis"] = r.filter_calibration->seed_median_nis;
  f["downweighted_updates"] = r.filter_downweighted;
  f["relocks"] = r.filter_relock_times.size();
  f["relock_times_s"] = r.filter_relock_times;
  if (r.smoother) {
    v["solver"] = smootherJson(*r.smoother, opt.smoother, trial.rate_hz);
  }
  v["time_s"] = stageTimesJson(r.times);
  v["profile"] = profileJson(r.profile);
  // The trial's warnings and the calibration's (bias directions the motion
  // left open).
  std::vector<std::string> warnings = check.warnings;
  const std::vector<WeakBiasAnalysis>* weak =
      r.smoother ? &r.smoother->weak_bias
                 : r.filter_calibration ? &r.filter_calibration->weak_bias : nullptr;
  if (weak) {
    for (std::string& w : weakBiasWarnings(*weak)) warnings.push_back(std::move(w));
  }
  if (r.heading_sigma) {
    // (0: the warning alone, whatever the limit; a refusal never gets here.)
    const std::string w = checkHeadingObservability(*r.heading_sigma, 0.0);
    if (!w.empty()) warnings.push_back(w);
  }
  for (const std::string& w : r.warnings) warnings.push_back(w);
  v["warnings"] = warnings;
  return v;
}

}  // namespace jointkin
