#include "jointkin/jointkin.hpp"

#include <algorithm>
#include <cmath>

#include "jointkin/anatomy/gait_cycles.hpp"
#include "jointkin/io/text_file.hpp"
#include "jointkin/log.hpp"
#include "jointkin/model/trial_check.hpp"
#include "jointkin/pairing/clock_offset.hpp"

namespace jointkin {

const char* version() { return JOINTKIN_VERSION; }

void checkGivenVector(const Vec3& v, const std::string& what, double max_norm, const char* unit) {
  if (!v.allFinite() || v.norm() > max_norm) {
    throw InputError(what, 0, 0,
                     "must be three finite numbers of length at most " + shortNumber(max_norm) +
                         " " + unit + " (got " + shortNumber(v[0]) + "," + shortNumber(v[1]) +
                         "," + shortNumber(v[2]) + ")");
  }
}

void checkStillStart(double still_s, const ImuTrial& trial) {
  if (still_s > 0.0 && still_s >= trial.duration()) {
    throw InputError::badSetting(Setting::StaticSeconds,
                                 "the still start (" + shortNumber(still_s) +
                                     " s) must be shorter than the trial (" +
                                     shortNumber(trial.duration()) + " s)");
  }
}

namespace {

/// Throws InputError naming `what` unless `ok`.
void require(bool ok, const std::string& what, const std::string& rule) {
  if (!ok) throw InputError(what, 0, 0, rule);
}

bool isLoss(const std::string& name) {
  return name == "huber" || name == "cauchy" || name == "none";
}

/// A cut-off: -1 (auto), 0 (off) or a positive frequency.
bool isCutoff(double hz) { return hz == -1.0 || (hz >= 0.0 && std::isfinite(hz)); }

}  // namespace

void checkEstimateOptions(const EstimateOptions& o) {
  const PipelineOptions& p = o.pipeline;
  if (p.r1.has_value() != p.r2.has_value()) {
    throw InputError::badSetting(Setting::JointCenterVectors, "give both r1 and r2, or neither");
  }
  require(p.acc_bias1.has_value() == p.acc_bias2.has_value(), "acc_bias1,acc_bias2",
          "give both acc_bias1 and acc_bias2, or neither");
  if (p.r1) checkGivenVector(*p.r1, "r1", 2.0, "m");
  if (p.r2) checkGivenVector(*p.r2, "r2", 2.0, "m");
  if (p.acc_bias1) checkGivenVector(*p.acc_bias1, "acc_bias1", 5.0, "m/s^2");
  if (p.acc_bias2) checkGivenVector(*p.acc_bias2, "acc_bias2", 5.0, "m/s^2");
  require(o.still_s >= 0.0 && std::isfinite(o.still_s), settingName(Setting::StaticSeconds),
          "must be >= 0 s");
  require(p.align_window_s > 0.0, "align_window_s", "must be positive");
  checkMinHeadingExcitation(p.min_heading_excitation);
  checkMaxHeadingSigma(p.max_heading_sigma_deg);
  require(isCutoff(p.derivative.lowpass_hz), "lowpass", "auto (-1), off (0) or a cut-off [Hz]");
  require(isCutoff(p.joint_center.lowpass_hz), "jc_lowpass", "auto (-1), off (0) or a cut-off [Hz]");
  require(p.joint_center.acc_bias_sigma >= 0.0, "jc_acc_bias", "must be >= 0 m/s^2");
  if (!isLoss(p.joint_center.loss)) {
    throw InputError::badSetting(Setting::Loss, "unknown loss '" + p.joint_center.loss +
                                                    "' (use huber, cauchy or none)");
  }
  const SmootherOptions& s = p.smoother;
  require(s.link_sigma >= 0.0, "link_sigma", "must be >= 0 m/s^2 (0 = from the residuals)");
  if (!isLoss(s.loss)) {
    throw InputError::badSetting(Setting::Loss,
                                 "unknown loss '" + s.loss + "' (use huber, cauchy or none)");
  }
  require(s.loss_scale > 0.0, "loss_scale", "must be positive");
  require(s.bias_segment_s >= 0.0, "bias_segment_s", "must be >= 0 s");
  if (!(s.max_iterations > 0)) {
    throw InputError::badSetting(Setting::MaxIterations, "must be positive");
  }
  require(s.threads >= 0, "threads", "must be >= 0 (0 = all cores)");
  require(p.filter.link_sigma > 0.0, "filter_link_sigma", "must be positive");
  require(p.filter.bias_random_walk > 0.0, "bias_rw", "must be positive");
  require(p.stream.calib_s >= 0.0 && p.stream.calib_s <= 3600.0, "calib_s",
          "must be in [0, 3600] s");
  if (o.anatomical) checkKneeCalibrationOptions(*o.anatomical);
}

JointAngles estimate(const ImuTrial& trial, const EstimateOptions& options) {
  checkEstimateOptions(options);
  checkStillStart(options.still_s, trial);
  PipelineOptions p = options.pipeline;
  p.stream.static_s = options.still_s;
  if (options.anatomical) poseSamples(trial, *options.anatomical);  // before the estimate
  const TrialCheck check = checkTrial(trial, options.still_s);
  PipelineResult res;
  try {
    res = estimateJointAngles(trial, check, p);
  } catch (const EstimationError&) {
    rethrowWithClockDriftHint(trial);
  }
  JointAngles a;
  a.method = res.method;
  a.t = trial.t;
  a.q_GS1 = res.q_GS1;
  a.q_GS2 = res.q_GS2;
  a.q_S1S2 = res.relative();
  a.euler = options.euler;
  a.angles_deg.reserve(a.q_S1S2.size());
  for (const Quat& q : a.q_S1S2) {
    a.angles_deg.push_back(eulerDegrees(q, a.euler));
  }
  a.sigma_rad = res.sigma_rel;
  a.calibration = res.calibration;
  a.calibration_source = res.calibration_source;
  a.calibration_covariance = res.calibration_covariance;
  a.warnings = check.warnings;
  a.heading = res.heading_sigma;
  if (res.heading_sigma) {
    const std::string w = checkHeadingObservability(*res.heading_sigma, 0.0);
    if (!w.empty()) a.warnings.push_back(w);
  }
  a.report = pipelineReport(trial, check, p, res);
  if (options.anatomical) {
    KneeCalibrationOptions ko = *options.anatomical;
    ko.still_s = options.still_s;
    a.anatomical = anatomicalAngles(trial, res, ko);
    a.report["anatomical"] = kneeCalibrationJson(a.anatomical->calibration);
    for (const auto& w : a.anatomical->calibration.warnings) a.warnings.push_back(w);
    if (options.gait) {
      std::string warning;
      a.report["gait"] = gaitReport(trial, a.anatomical->angles_deg, &warning);
      if (!warning.empty()) {
        logger().warn("{}: {}", trial.source, warning);
        a.warnings.push_back(warning);
      }
    }
  }
  return a;
}

namespace {

/// The knee's calibration and angles from `in`; `sigma_rel` (the filter's
/// 1-sigma of q_S1S2, or empty) gives the angles' sigma.
AnatomicalAngles kneeAnglesOf(const ImuTrial& trial, const KneeCalibrationInput& in,
                              const KneeCalibrationOptions& options) {
  const std::vector<Vec3>& sigma_rel = in.sigma_rel;
  AnatomicalAngles out;
  out.calibration = calibrateKnee(trial, in, options);
  for (const auto& w : out.calibration.warnings) logger().warn("{}: {}", trial.source, w);
  out.angles_deg.reserve(in.q_S1S2.size());
  for (const Quat& q : in.q_S1S2) out.angles_deg.push_back(kneeAnglesDeg(q, out.calibration));
  if (!sigma_rel.empty()) {
    out.sigma_deg.reserve(in.q_S1S2.size());
    for (std::size_t k = 0; k < in.q_S1S2.size(); ++k) {
      out.sigma_deg.push_back(kneeAngleSigmaDeg(in.q_S1S2[k], sigma_rel[k], out.calibration));
    }
  }
  return out;
}

}  // namespace

AnatomicalAngles anatomicalAngles(const ImuTrial& trial, const PipelineResult& res,
                                  const KneeCalibrationOptions& options) {
  KneeCalibrationInput in;
  in.q_S1S2 = res.relative();
  in.r1 = res.calibration.r1;
  in.r2 = res.calibration.r2;
  in.acc_bias1 = res.calibration.b1;
  in.acc_bias2 = res.calibration.b2;
  in.gyr_bias1 = res.prep.gyr_bias1;
  in.gyr_bias2 = res.prep.gyr_bias2;
  in.pose_orientation_reliable = res.method != "filter";
  in.sigma_rel = res.sigma_rel;
  return kneeAnglesOf(trial, in, options);
}

AnglesTable anglesTable(const JointAngles& a) {
  AnglesTable table;
  table.t = a.t;
  table.q_S1S2 = a.q_S1S2;
  table.sigma_rad = a.sigma_rad;
  table.euler = a.euler;
  if (a.anatomical) {
    table.anatomical_deg = a.anatomical->angles_deg;
    table.anatomical_sigma_deg = a.anatomical->sigma_deg;
  }
  return table;
}

JointAngles smooth(const ImuTrial& trial, const EstimateOptions& options) {
  EstimateOptions o = options;
  o.pipeline.method = "smooth";
  return estimate(trial, o);
}

JointAngles filter(const ImuTrial& trial, const EstimateOptions& options) {
  EstimateOptions o = options;
  o.pipeline.method = "filter";
  return estimate(trial, o);
}

void filterStream(TrialStreamReader& reader, StreamFilter& filter,
                  const std::function<void(const std::vector<AngleRow>&)>& emit) {
  std::vector<AngleRow> rows;
  auto hand_on = [&]() {
    for (std::size_t i = 0; i < rows.size(); ++i) {
      if (!rows[i].q_S1S2.coeffs().allFinite() || !rows[i].sigma_rad.allFinite()) {
        const double t = rows[i].t;
        rows.resize(i);  // the good rows before it
        if (!rows.empty()) emit(rows);
        throw EstimationError("the filter diverged (NaN) at t = " + shortNumber(t) +
                              " s; the stream ends here");
      }
    }
    if (!rows.empty()) emit(rows);
    rows.clear();
  };
  TrialRow row;
  try {
    while (reader.next(row)) {
      filter.push(row, rows);
      if (!rows.empty()) hand_on();
    }
  } catch (const InputError&) {
    // Everything before the bad row (the last two rows with the end-of-stream
    // differences), then the error ends the stream.
    try {
      filter.finish(rows);
    } catch (const EstimationError&) {
      // too short to calibrate: nothing to hand on
    }
    hand_on();
    throw;
  }
  filter.finish(rows);
  hand_on();
}

namespace {

/// The joint index of each knee, checked before anything is estimated: a
/// joint of the spec, named once, its options valid, its pose in the trial.
std::vector<std::size_t> kneeJoints(const ChainTrial& trial, const ChainSpec& spec,
                                    const std::vector<ChainKnee>& knees) {
  std::vector<std::size_t> index;
  ImuTrial times;  // poseSamples reads the time stamps only
  times.t = trial.t;
  times.rate_hz = trial.rate_hz;
  for (const ChainKnee& k : knees) {
    std::size_t j = 0;
    while (j < spec.joints.size() && ChainSpec::jointName(trial.names, spec.joints[j]) != k.joint) ++j;
    if (j == spec.joints.size()) {
      throw InputError::badSetting(Setting::Knees, "'" + k.joint +
                                                       "' is not a joint of the chain (its joints: " +
                                                       spec.jointList(trial.names) + ")");
    }
    if (std::find(index.begin(), index.end(), j) != index.end()) {
      throw InputError::badSetting(Setting::Knees, "knee '" + k.joint + "' is given twice");
    }
    checkKneeCalibrationOptions(k.options);
    poseSamples(times, k.options);
    index.push_back(j);
  }
  return index;
}

ChainAngles chainAngles(const ChainTrial& trial, const ChainSpec& spec, const ChainOptions& options,
                        const EulerSequence& euler, const std::vector<ChainKnee>& knees) {
  const std::vector<std::size_t> knee_joint = kneeJoints(trial, spec, knees);
  ChainResult res = estimateChain(trial, spec, options);
  ChainAngles out;
  out.t = trial.t;
  out.sensors = trial.names;
  out.euler = euler;
  out.report = chainReport(trial, spec, options, res);
  for (ChainJointEstimate& je : res.joints) {
    ChainJointAngles j;
    j.name = je.name;
    j.parent = trial.names[je.link.parent];
    j.child = trial.names[je.link.child];
    j.calibration = je.calibration;
    j.angles_deg.reserve(je.q_rel.size());
    for (const Quat& q : je.q_rel) j.angles_deg.push_back(eulerDegrees(q, euler));
    j.q = std::move(je.q_rel);
    j.sigma_rad = std::move(je.sigma_rel);
    out.joints.push_back(std::move(j));
  }
  // Each knee as the two-sensor anatomicalAngles(): the joint's relative
  // orientation, r and biases, its sensors' gyro biases.
  for (std::size_t i = 0; i < knees.size(); ++i) {
    ChainJointAngles& j = out.joints[knee_joint[i]];
    const ChainLink& l = spec.joints[knee_joint[i]];
    KneeCalibrationInput in;
    in.q_S1S2 = j.q;
    in.r1 = j.calibration.r1;
    in.r2 = j.calibration.r2;
    in.acc_bias1 = j.calibration.b1;
    in.acc_bias2 = j.calibration.b2;
    in.gyr_bias1 = res.gyr_bias[l.parent];
    in.gyr_bias2 = res.gyr_bias[l.child];
    in.pose_orientation_reliable = options.method != "filter";
    try {
      in.sigma_rel = j.sigma_rad;
      j.anatomical = kneeAnglesOf(trial.pair(l.parent, l.child), in, knees[i].options);
    } catch (const EstimationError& e) {
      throw EstimationError("knee " + j.name + ": " + e.what(), e.setting(), e.settingValue());
    }
    out.report["joints"][knee_joint[i]]["anatomical"] = kneeCalibrationJson(j.anatomical->calibration);
  }
  out.q_GS = std::move(res.q_GS);
  return out;
}

}  // namespace

ChainAngles smoothChain(const ChainTrial& trial, const ChainSpec& spec, const ChainOptions& options,
                        const EulerSequence& euler, const std::vector<ChainKnee>& knees) {
  ChainOptions o = options;
  o.method = "smooth";
  return chainAngles(trial, spec, o, euler, knees);
}

std::vector<char> scorableJoints(const ChainReference& ref,
                                 const std::vector<std::pair<std::string, std::string>>& joints) {
  std::vector<char> ok;
  std::string missing;
  for (const auto& [parent, child] : joints) {
    ok.push_back(0);
    for (const std::string* s : {&parent, &child}) {
      if (ref.find(*s) == ref.names.size() && missing.find("'" + *s + "'") == std::string::npos) {
        missing += (missing.empty() ? "'" : ", '") + *s + "'";
      }
    }
    ok.back() = ref.find(parent) < ref.names.size() && ref.find(child) < ref.names.size();
  }
  if (std::find(ok.begin(), ok.end(), 1) == ok.end()) {
    std::string bodies;
    for (const std::string& n : ref.names) bodies += (bodies.empty() ? "'" : ", '") + n + "'";
    throw InputError(ref.source, 1, 0,
                     "no joint can be scored: the reference's bodies (" + bodies +
                         ") lack sensor " + missing +
                         " (a body's columns are NAME_q_w, NAME_q_x, NAME_q_y, NAME_q_z with "
                         "its sensor's NAME)");
  }
  return ok;
}

std::vector<std::optional<Evaluation>> evaluateChain(const ChainAngles& angles,
                                                     const ChainReference& ref,
                                                     const ChainTrial* trial,
                                                     const EvaluationOptions& options) {
  EvaluationOptions o = options;
  o.euler = angles.euler;
  std::vector<std::pair<std::string, std::string>> joints;
  for (const ChainJointAngles& j : angles.joints) joints.emplace_back(j.parent, j.child);
  const std::vector<char> ok = scorableJoints(ref, joints);
  std::vector<std::optional<Evaluation>> out(angles.joints.size());
  for (std::size_t i = 0; i < angles.joints.size(); ++i) {
    if (!ok[i]) continue;
    const ChainJointAngles& j = angles.joints[i];
    AnglesTable table;
    table.t = angles.t;
    table.q_S1S2 = j.q;
    table.sigma_rad = j.sigma_rad;
    table.euler = angles.euler;
    const Reference pair = ref.pair(ref.find(j.parent), ref.find(j.child));
    try {
      if (trial) {
        out[i] = evaluateAngles(table, pair, trial->pairNamed(j.parent, j.child), o);
      } else {
        out[i] = evaluateAngles(table, pair, o);
      }
    } catch (const EstimationError& e) {
      throw EstimationError("joint " + j.name + ": " + e.what(), e.setting(), e.settingValue());
    }
  }
  return out;
}

ChainAngles filterChain(const ChainTrial& trial, const ChainSpec& spec, const ChainOptions& options,
                        const EulerSequence& euler, const std::vector<ChainKnee>& knees) {
  ChainOptions o = options;
  o.method = "filter";
  return chainAngles(trial, spec, o, euler, knees);
}

}  // namespace jointkin
