#include "jointkin/chain/chain_estimator.hpp"

#include <algorithm>
#include <chrono>
#include <cstring>
#include <optional>
#include <thread>

#include "jointkin/error.hpp"
#include "jointkin/estimation/filter.hpp"
#include "jointkin/log.hpp"
#include "jointkin/parallel.hpp"

namespace jointkin {

namespace {

/// The joints' names ("parent-child"), in the result's order.
std::vector<std::string> jointNames(const ChainResult& r) {
  std::vector<std::string> names;
  for (const ChainJointEstimate& je : r.joints) names.push_back(je.name);
  return names;
}

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

/// The two-sensor trial checks that refuse or repair (model/trial_check.hpp),
/// joint by joint: a sensor saturating beyond kMaxGyroSaturated /
/// kMaxAccSaturated refuses the chain, naming the joint; isolated one-sample
/// spikes are replaced by their neighbours' mean (a sensor in two joints is
/// repaired alike: its neighbours stay untouched, so a second repair of the
/// same sample changes nothing). The repaired trial, if any sample was.
std::optional<ChainTrial> checkedChain(const ChainTrial& trial, const ChainSpec& spec, double static_s) {
  std::optional<ChainTrial> out;
  for (const ChainLink& l : spec.joints) {
    const TrialCheck check = checkTrial(trial.pair(l.parent, l.child), static_s);
    try {
      checkSaturation(check);
    } catch (const EstimationError& e) {
      // The two-sensor message's "sensor 1/2" are the joint's parent and child.
      std::string m = e.what();
      for (const auto& [which, name] : {std::pair{"sensor 1's", trial.names[l.parent]},
                                        std::pair{"sensor 2's", trial.names[l.child]}}) {
        if (const auto at = m.find(which); at != std::string::npos) m.replace(at, std::strlen(which), name + "'s");
      }
      throw EstimationError("joint " + ChainSpec::jointName(trial.names, l) + ": " + m);
    }
    for (const ChannelSpikes& c : check.spikes) {
      if (!out) out = trial;
      const std::size_t sensor = c.block < 2 ? l.parent : l.child;
      repairSpikes(c, c.block % 2 == 0 ? out->acc[sensor] : out->gyr[sensor]);
    }
  }
  return out;
}

}  // namespace

void checkChainOptions(const ChainOptions& options) {
  const PipelineOptions& opt = options.pipeline;
  checkMinHeadingExcitation(opt.min_heading_excitation);
  checkMaxHeadingSigma(opt.max_heading_sigma_deg);
  if (opt.r1 || opt.r2 || opt.acc_bias1 || opt.acc_bias2) {
    throw InputError::badSetting(Setting::JointCenterVectors,
                                 "a chain estimates r and the accelerometer biases per joint; "
                                 "given values are for two sensors");
  }
  if (options.method != "smooth" && options.method != "filter") {
    throw InputError("method", 0, 0,
                     "unknown chain method '" + options.method + "' (use smooth or filter)");
  }
}

void forEachJointPair(const ChainTrial& trial, const ChainSpec& spec, const ChainOptions& options,
                      const char* stage,
                      const std::function<void(std::size_t, ImuTrial&&)>& start) {
  const std::size_t J = spec.joints.size();
  const int threads = options.pipeline.smoother.threads;
  parallelFor(J, threads > 0 ? static_cast<unsigned>(threads) : 0u, [&](std::size_t j) {
    const ChainLink& l = spec.joints[j];
    logger().info("{}: joint {} ({}/{}): {}", trial.source, ChainSpec::jointName(trial.names, l),
                  j + 1, J, stage);
    start(j, trial.pair(l.parent, l.child));
  });
}

ChainResult estimateChain(const ChainTrial& input, const ChainSpec& spec,
                          const ChainOptions& options) {
  checkChainOptions(options);
  const std::optional<ChainTrial> repaired = checkedChain(input, spec, options.static_s);
  const ChainTrial& trial = repaired ? *repaired : input;
  if (options.method == "filter") {
    if (options.calib_s > 0.0 || options.calibrate == "none" || !options.filter_smoother_calibration) {
      return runChainFilter(trial, spec, options);
    }
    // Offline: the chain smoother's calibration solve, then the filter with it.
    ChainOptions co = options;
    co.method = "smooth";
    // The filter's start from the chain's own solve ("pairs" started it
    // no better: 8 seeds of 180 s, the knee against alone +0.023 deg on good
    // chair rises, +0.285 consumer, against +0.032 / +0.378 with rb).
    if (co.calibrate == "pairs") co.calibrate = "rb";
    co.pipeline.smoother.refine_full_rate = false;
    co.pipeline.smoother.log_label += " [filter calibration]";
    // The heading's verdict after the inner solve, outside its fallback.
    co.pipeline.max_heading_sigma_deg = 0.0;
    ChainResult cal;
    try {
      cal = estimateChain(trial, spec, co);
    } catch (const EstimationError& e) {
      // A link that fits nowhere is no calibration failure: the filter with
      // the fits would run on it (a gyro read in deg/s: exit 0, the filter's
      // links at median NIS 4-79 by their re-locks).
      if (e.setting() == Setting::GyrUnit) throw;
      // The filter does not need the chain smoother's calibration to run: it
      // keeps the joint-centre fits (and their refits), as the two-sensor
      // filter keeps the fit's, and says so.
      const std::string why = e.withoutAdvice();
      logger().warn("{}: the chain smoother's calibration failed ({}): filtering with the "
                    "joint-centre fits",
                    trial.source, why);
      ChainResult res = runChainFilter(trial, spec, options);
      res.calibration_fallback = why;
      return res;
    }
    ChainFilterStart start;
    for (const ChainJointEstimate& je : cal.joints) {
      start.joints.push_back(je.calibration);
      start.joint_centers.push_back(je.joint_center);
    }
    for (const auto& q : cal.q_GS) start.q0.push_back(q.front());
    for (const ChainJointEstimate& je : cal.joints) {
      if (je.heading_sigma) {
        checkHeadingObservability(*je.heading_sigma, options.pipeline.max_heading_sigma_deg, je.name);
      }
    }
    ChainResult res = runChainFilter(trial, spec, options, &start);
    for (std::size_t j = 0; j < res.joints.size() && j < cal.joints.size(); ++j) {
      res.joints[j].heading_sigma = cal.joints[j].heading_sigma;
    }
    res.filter_smoother_iterations = cal.smoother.calibrationSolveIterations();
    res.times.initialise += cal.times.preprocess + cal.times.joint_center + cal.times.initialise +
                            cal.times.solve;
    return res;
  }
  const PipelineOptions& opt = options.pipeline;
  // The chain smoother's options, checked before any work.
  SmootherOptions so = opt.smoother;
  const bool by_pairs = options.calibrate == "pairs";
  setCalibrationMode(so, by_pairs ? "none" : options.calibrate);
  const std::size_t N = trial.sensors(), J = spec.joints.size();
  ChainResult res;
  ChainInputs chain;
  chain.dt = trial.dt();
  chain.sensors.resize(N);
  chain.joints.resize(J);
  chain.calibration.r_parent.resize(J);
  chain.calibration.r_child.resize(J);
  // Every joint its own bias correction per sensor (ChainJoint::bias_parent,
  // bias_child = 2j, 2j + 1), as each pair re-estimates its two: one
  // correction per sensor shared by its joints let the conflict between a
  // middle sensor's two links drive the corrections to 0.5-1.3 m/s^2 on a
  // consumer-grade ergometer (knee 10 deg against 0.5 solved as a pair).
  chain.calibration.acc_bias.assign(2 * J, Vec3::Zero());
  res.gyr_noise.assign(N, 0.0);
  res.gyr_bias.assign(N, Vec3::Zero());
  res.gyr_bias_sigma.assign(N, 0.0);
  res.q_GS.assign(N, {});
  res.joints.resize(J);

  // Each sensor's steps come from the first joint it is in.
  std::vector<std::size_t> owner(N, J);
  for (std::size_t j = J; j-- > 0;) {
    owner[spec.joints[j].parent] = j;
    owner[spec.joints[j].child] = j;
  }
  // Every joint started as a pair, the joints in parallel (one core each).
  std::vector<PipelineResult> prs(J);
  std::vector<SmootherStart> sts(J);
  std::vector<LinkCalibration> pair_cal(J);
  std::vector<WeakBiasAnalysis> pair_weak(J);
  std::vector<int> pair_iterations(J, 0);
  std::vector<HeadingSamples> heading_samples(J);
  forEachJointPair(trial, spec, options, by_pairs ? "start and calibration" : "start",
                   [&](std::size_t j, ImuTrial&& pair) {
    const ChainLink& l = spec.joints[j];
    const TrialCheck check = checkTrial(pair, options.static_s);
    SmootherStart st;
    try {
      st = startSmoother(pair, check, opt, prs[j]);
    } catch (const EstimationError& e) {
      // Which joint: the two-sensor message names neither sensor. The
      // two-sensor settings it may suggest (given r) are not a chain's.
      std::string m = e.what();
      const std::string given = ", or give the vectors (r1,r2)";
      if (const auto at = m.find(given); at != std::string::npos) m.erase(at, given.size());
      throw EstimationError("joint " + ChainSpec::jointName(trial.names, l) + ": " + m);
    }
    // A link that fits nowhere (the two-sensor smoother's check, before its
    // solve: a gyro read in deg/s ran the pairs' solves to 100 iterations and
    // "allow more iterations").
    checkLinkConsistency(prs[j].filter_median_nis,
                         "joint " + ChainSpec::jointName(trial.names, l) + ": the smoother's start filter");
    heading_samples[j] = headingSamples(pair.acc1, st.prep.gyr1, st.prep.dgyr1, pair.acc2,
                                        st.prep.gyr2, st.prep.dgyr2, pair.dt());
    if (by_pairs) {
      // The pair's calibration solve (its reduced rate, no full-rate pass):
      // r, the biases and the orientations the chain starts from.
      // (The steps are moved in and back: 1 h of four sensors peaked at
      // 2.3 GB with a copy.)
      ChainInputs pc = chainFromLink(std::move(st.in));
      if (prs[j].joint_center->hinge) {
        pc.joints[0].hinge_direction = prs[j].joint_center->weakest_direction;
      }
      SmootherOptions po = opt.smoother;
      po.calibrate = true;
      po.fix_r = po.fix_bias = false;
      po.refine_full_rate = false;
      po.covariance = false;
      // The joints run in parallel: each its share of the cores.
      const unsigned cores = std::max(1u, std::thread::hardware_concurrency());
      if (po.threads <= 0) po.threads = static_cast<int>(std::max<std::size_t>(1, cores / J));
      po.log_label += " [" + ChainSpec::jointName(trial.names, l) + "]";
      // A trial the pair would solve in windows: the chain's shorter ones
      // (the joints' solves run side by side; 1 h of four sensors peaked
      // at 2.2 GB with the pair's 600-s windows).
      const double length_s = static_cast<double>(pair.size()) * pair.dt();
      if (J > 1 && options.window_s > 0.0 && po.window_s > 0.0 &&
          length_s > po.window_s + 2.0 * po.margin_s) {
        po.window_s = std::min(po.window_s, options.window_s);
      }
      std::vector<std::vector<Quat>> q0(2);
      q0[0] = std::move(st.q_GS1);
      q0[1] = std::move(st.q_GS2);
      SmootherResult sm =
          runSmootherWindowed(pc, {st.prep.gyr_noise1, st.prep.gyr_noise2}, q0, po);
      pair_cal[j] = jointCalibration(sm.calibration, 0, pc.joints[0]);
      sensorStepsToLink(std::move(pc.sensors[0]), st.in, true);
      sensorStepsToLink(std::move(pc.sensors[1]), st.in, false);
      if (!sm.weak_bias.empty()) pair_weak[j] = sm.weak_bias[0];
      pair_iterations[j] = sm.calibrationSolveIterations();
      st.q_GS1 = std::move(sm.q_GS[0]);
      st.q_GS2 = std::move(sm.q_GS[1]);
    }
    // Keep what the chain takes (memory: 1 h of four sensors): the
    // steps of the sensors this joint is the first of; the a_jc
    // are formed anew.
    st.prep.gyr1.resize(3, 0);
    st.prep.gyr2.resize(3, 0);
    st.prep.dgyr1.resize(3, 0);
    st.prep.dgyr2.resize(3, 0);
    st.prep.dgyr_err1.resize(3, 0);
    st.prep.dgyr_err2.resize(3, 0);
    st.in.a1.resize(3, 0);
    st.in.a2.resize(3, 0);
    if (owner[l.parent] != j) {
      st.in.y1.resize(3, 0);
      st.in.K1 = {};
      st.in.phi1 = {};
      st.in.dq1 = {};
      st.in.dw_err1.resize(3, 0);
    }
    if (owner[l.child] != j) {
      st.in.y2.resize(3, 0);
      st.in.K2 = {};
      st.in.dw_err2.resize(3, 0);
      st.in.phi2 = {};
      st.in.dq2 = {};
    }
    sts[j] = std::move(st);
  });
  for (std::size_t j = 0; j < J; ++j) {
    const ChainLink& l = spec.joints[j];
    ChainJointEstimate& je = res.joints[j];
    je.name = ChainSpec::jointName(trial.names, l);
    je.link = l;
    const PipelineResult& pr = prs[j];
    SmootherStart& st = sts[j];
    res.times.preprocess += pr.times.preprocess;
    res.times.joint_center += pr.times.joint_center;
    res.times.initialise += pr.times.initialise;
    je.joint_center = *pr.joint_center;
    je.heading = pr.heading;
    je.filter_mean_nis = pr.filter_mean_nis;
    je.filter_median_nis = pr.filter_median_nis;
    chain.calibration.r_parent[j] = by_pairs ? pair_cal[j].r1 : pr.joint_center->r1;
    chain.calibration.r_child[j] = by_pairs ? pair_cal[j].r2 : pr.joint_center->r2;
    // The joint's own fit of its sensors' biases (ChainJoint::acc_offset_*),
    // held: a sensor's biases from two joints' fits differ by more than the
    // link tolerates (averaged, or weighed by the fits' information, the
    // knee lost 0.05-0.1 deg on simulated gait against per-joint values).
    chain.joints[j].acc_offset_parent = by_pairs ? pair_cal[j].b1 : pr.joint_center->acc_bias1;
    chain.joints[j].acc_offset_child = by_pairs ? pair_cal[j].b2 : pr.joint_center->acc_bias2;
    chain.joints[j].parent = l.parent;
    chain.joints[j].child = l.child;
    chain.joints[j].bias_parent = 2 * j;
    chain.joints[j].bias_child = 2 * j + 1;
    if (pr.joint_center->hinge) chain.joints[j].hinge_direction = pr.joint_center->weakest_direction;
    // A sensor's steps and noise from its first joint.
    for (const bool parent : {true, false}) {
      const std::size_t i = parent ? l.parent : l.child;
      if (owner[i] != j) continue;
      chain.sensors[i] = sensorStepsFromLink(std::move(st.in), parent);
      res.gyr_noise[i] = parent ? st.prep.gyr_noise1 : st.prep.gyr_noise2;
      res.gyr_bias[i] = parent ? st.prep.gyr_bias1 : st.prep.gyr_bias2;
      res.gyr_bias_sigma[i] = parent ? st.prep.gyr_bias_sigma1 : st.prep.gyr_bias_sigma2;
    }
    // Starting orientations composed down the tree: the root's from its
    // first joint, each child's = its parent's x the joint's relative one.
    // (The root's first joint keeps its pair's orientations as they are.)
    if (res.q_GS[l.parent].empty()) {
      res.q_GS[l.parent] = st.q_GS1;
      res.q_GS[l.child] = st.q_GS2;
    } else {
      std::vector<Quat>& qc = res.q_GS[l.child];
      const std::vector<Quat>& qp = res.q_GS[l.parent];
      qc.resize(qp.size());
      for (std::size_t k = 0; k < qp.size(); ++k) {
        qc[k] = (qp[k] * st.q_GS1[k].conjugate() * st.q_GS2[k]).normalized();
      }
    }
    st = SmootherStart{};  // its arrays are no longer needed
  }
  // The pairs' calibration into the result (their weak bias directions,
  // their solves' iterations), and every joint's relative orientation.
  auto notePairCalibration = [&]() {
    res.pair_calibration = true;
    res.smoother.calibrated = true;
    res.smoother.weak_bias = pair_weak;
    res.smoother.calibration_iterations =
        *std::max_element(pair_iterations.begin(), pair_iterations.end());
    res.smoother.calibration_rate_hz = opt.smoother.calibration_rate_hz;
  };
  auto finishJoints = [&](const std::vector<LinkCalibration>& cal) {
    for (std::size_t j = 0; j < J; ++j) {
      ChainJointEstimate& je = res.joints[j];
      je.calibration = cal[j];
      const auto& qp = res.q_GS[je.link.parent];
      const auto& qc = res.q_GS[je.link.child];
      je.q_rel.resize(qp.size());
      for (std::size_t k = 0; k < qp.size(); ++k) je.q_rel[k] = qp[k].conjugate() * qc[k];
    }
    // Every joint's relative heading at the estimate; a joint the motion
    // leaves it undetermined is refused by name (heading_observability.hpp).
    for (std::size_t j = 0; j < J; ++j) {
      ChainJointEstimate& je = res.joints[j];
      je.heading_sigma = headingObservability(heading_samples[j], res.q_GS[je.link.parent],
                                              res.q_GS[je.link.child], je.calibration);
      const std::string w =
          checkHeadingObservability(*je.heading_sigma, opt.max_heading_sigma_deg, je.name);
      if (!w.empty()) logger().warn("{}: smoother: {}", trial.source, w);
    }
  };
  if (by_pairs && !so.refine_full_rate) {
    // No chain solve: the pairs' calibrations and orientations (composed
    // down the tree) are the answer.
    notePairCalibration();
    finishJoints(pair_cal);
    return res;
  }
  chain.recalibrate(chain.calibration);

  auto t = Clock::now();
  so.log_label += " [chain]";
  // The chain report has no calibration sigmas (yet): not worth the
  // covariance's 1-2 s on a 7-min trial.
  so.covariance = false;
  if (options.max_rate_hz > 0.0) so.max_rate_hz = options.max_rate_hz;
  if (options.calibration_rate_hz > 0.0) so.calibration_rate_hz = options.calibration_rate_hz;
  if (options.window_s > 0.0) so.window_s = options.window_s;
  res.smoother = runSmootherWindowed(chain, res.gyr_noise, res.q_GS, so);
  res.times.solve = since(t);
  for (const auto& q : res.smoother.q_GS) {
    for (const auto& x : q) {
      if (!x.coeffs().allFinite()) throw EstimationError("the chain smoother diverged (NaN)");
    }
  }
  res.q_GS = std::move(res.smoother.q_GS);
  res.smoother.q_GS.clear();
  if (by_pairs) notePairCalibration();  // the calibration the chain held
  std::vector<LinkCalibration> held(J);
  for (std::size_t j = 0; j < J; ++j) held[j] = jointCalibration(res.smoother.calibration, j, chain.joints[j]);
  finishJoints(held);
  for (const std::string& w : weakBiasWarnings(res.smoother.weak_bias, jointNames(res))) {
    logger().warn("{}: smoother: {}", trial.source, w);
  }
  return res;
}

Json chainReport(const ChainTrial& trial, const ChainSpec& spec, const ChainOptions& options,
                 const ChainResult& r) {
  using Value = Json;
  Value v = Value::object();
  const bool filter = r.method == "filter";
  v["method"] = r.method;
  v["input"] = trial.source;
  v["version"] = JOINTKIN_VERSION;
  v["samples"] = trial.size();
  v["rate_hz"] = trial.rate_hz;
  v["duration_s"] = trial.size() * trial.dt();
  v["sensors"] = trial.names;
  v["root"] = trial.names[spec.root];
  Value joints = Value::array();
  for (const auto& je : r.joints) {
    Value e = Value::object();
    e["name"] = je.name;
    e["parent"] = trial.names[je.link.parent];
    e["child"] = trial.names[je.link.child];
    e["r_parent"] = je.calibration.r1;
    e["r_child"] = je.calibration.r2;
    e["acc_bias_parent"] = je.calibration.b1;
    e["acc_bias_child"] = je.calibration.b2;
    if (filter) {
      e["mean_nis"] = je.filter_mean_nis;
      e["median_nis"] = je.filter_median_nis;
      e["link_sigma_used_m_s2"] = je.link_sigma;
      e["relocks"] = je.relock_times.size();
      e["relock_times_s"] = je.relock_times;
    } else {
      e["start_filter_mean_nis"] = je.filter_mean_nis;
      e["start_filter_median_nis"] = je.filter_median_nis;
    }
    e["joint_center"] = jointCenterJson(je.joint_center);
    if (je.heading_sigma && je.heading_sigma->computed()) {
      e["heading_observability"] =
          headingObservabilityJson(*je.heading_sigma, options.pipeline.max_heading_sigma_deg);
    }
    if (je.heading) {
      e["heading_excitation"] =
          headingExcitationJson(*je.heading, options.pipeline.min_heading_excitation, "parent", "child");
    }
    joints.push_back(e);
  }
  v["joints"] = joints;
  Value& sensors = v["sensor_calibration"];
  for (std::size_t i = 0; i < trial.sensors(); ++i) {
    Value& e = sensors[trial.names[i]];
    e["gyr_bias"] = r.gyr_bias[i];
    e["gyr_noise_rad_s"] = r.gyr_noise[i];
    // With a still start (as the two-sensor report's preprocess.gyr_bias_sigma1/2).
    if (i < r.gyr_bias_sigma.size() && r.gyr_bias_sigma[i] > 0.0) {
      e["gyr_bias_sigma_rad_s"] = r.gyr_bias_sigma[i];
    }
  }
  if (filter) {
    // Each joint's link holds its own fit's biases (acc_bias_parent/child)
    // and r refitted with the filter's orientations (offline).
    v["calibration_source"] =
        r.filter_smoother_iterations > 0 ? "chain smoother"
        : r.filter_refits > 0            ? "joint-centre fits; r refitted with the filter's orientations"
                                         : "joint-centre fits";
    Value& f = v["filter"];
    const FilterOptions& fo = options.pipeline.filter;
    f["link_sigma_m_s2"] = fo.link_sigma;
    f["huber_k"] = fo.huber_k;
    f["init_sigma_root_rad"] = fo.init_sigma1;
    f["init_sigma_rad"] = r.filter_init_sigma > 0.0 ? r.filter_init_sigma : fo.init_sigma2;
    f["update_rate_hz"] = r.filter_update_hz;
    f["calibration_window_s"] = options.calib_s > 0.0 ? Value(options.calib_s) : Value("whole trial");
    f["calibration_samples"] = r.filter_calibration_samples;
    f["downweighted_updates"] = r.filter_downweighted;
    f["r_refits"] = r.filter_refits;
    f["r_refit_last_change_m"] = r.filter_refit_change_m;
    f["r_refit_undone"] = r.filter_refit_undone;
    f["calibration_solve_iterations"] = r.filter_smoother_iterations;
    if (!r.calibration_fallback.empty()) {
      f["calibration_solve_failed"] = r.calibration_fallback;
    }
  } else {
    v["calibration_source"] = r.pair_calibration     ? "each joint's two-sensor smoother"
                              : r.smoother.calibrated ? "smoother"
                                                      : "joint-centre fits";
    v["solver"] = smootherJson(r.smoother, options.pipeline.smoother, trial.rate_hz);
  }
  v["time_s"] = stageTimesJson(r.times);
  // What the log warned of: bias directions a joint's motion left open, a
  // failed calibration solve.
  std::vector<std::string> warnings = weakBiasWarnings(r.smoother.weak_bias, jointNames(r));
  if (!r.calibration_fallback.empty()) {
    warnings.push_back("the chain smoother's calibration failed (" + r.calibration_fallback +
                       "): filtered with the joint-centre fits");
  }
  v["warnings"] = warnings;
  return v;
}

}  // namespace jointkin
