// jointkin: the public C++ API (`#include <jointkin/jointkin.hpp>`, link
// `jointkin::jointkin`). docs/library.md has a complete example.
//
//   ImuTrial trial = readTrialCsv("trial.csv");            // or trialFromArrays(...)
//   JointAngles a = smooth(trial);                         // or filter(trial, options)
//   a.q_S1S2[k], a.angles_deg[k], a.calibration.r1, a.report
//
// Everything these declarations reach is installed, but only this header,
// error.hpp and the types it names are the stable interface; the rest of the
// headers are the implementation's. Errors are thrown as InputError (bad
// input or settings; exit 2 in the CLI) and EstimationError (no trustworthy
// result; exit 1), both jointkin::Error, whose setting() names the library
// setting that bears on the problem.
#pragma once

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "jointkin/anatomy/knee.hpp"
#include "jointkin/chain/chain_estimator.hpp"
#include "jointkin/io/chain_csv.hpp"
#include "jointkin/error.hpp"
#include "jointkin/estimation/pipeline.hpp"
#include "jointkin/estimation/stream_filter.hpp"
#include "jointkin/evaluation/evaluate.hpp"
#include "jointkin/io/angles_csv.hpp"
#include "jointkin/io/json_file.hpp"
#include "jointkin/io/trial_arrays.hpp"
#include "jointkin/io/trial_csv.hpp"
#include "jointkin/io/trial_stream.hpp"
#include "jointkin/io/trial_writer.hpp"
#include "jointkin/math/euler.hpp"

namespace jointkin {

/// The library's version, "MAJOR.MINOR.PATCH".
const char* version();

/// Anatomical knee angles of an estimate (anatomy/knee.hpp): the functional
/// calibration and per sample (flexion, adduction, internal rotation) [deg];
/// for the filter also their 1-sigma [deg].
struct AnatomicalAngles {
  KneeCalibration calibration;
  std::vector<Vec3> angles_deg, sigma_deg;
};

/// Calibrates the knee from the trial and the estimate (its relative
/// orientation, r, accelerometer and gyro biases) and computes the angles.
/// Throws EstimationError (no standing pose, not upright, no knee motion).
AnatomicalAngles anatomicalAngles(const ImuTrial& trial, const PipelineResult& result,
                                  const KneeCalibrationOptions& options);

/// What smooth() and filter() return.
struct JointAngles {
  std::string method;                  ///< "smooth" or "filter"
  std::vector<double> t;               ///< time [s], one per sample
  std::vector<Quat> q_GS1, q_GS2;      ///< sensor orientations in one common frame G
  std::vector<Quat> q_S1S2;            ///< relative orientation, q_GS1* q_GS2 (paper eq. 10)
  EulerSequence euler;                 ///< the sequence of angles_deg
  std::vector<Vec3> angles_deg;        ///< intrinsic Euler angles of q_S1S2 [deg]
  std::vector<Vec3> sigma_rad;         ///< filter: 1-sigma of q_S1S2 about S1's axes [rad]
  LinkCalibration calibration;         ///< r1, r2 [m] and accelerometer biases b1, b2 [m/s^2]
  std::string calibration_source;      ///< "smoother", "joint-centre fit", "given", ...
  Eigen::MatrixXd calibration_covariance;  ///< 12x12 (r1, r2, b1, b2) when known, else 0x0
  std::vector<std::string> warnings;   ///< about the input (units, still start, saturation)
  /// How well the data determine the relative heading at the estimate
  /// (offline runs; estimation/heading_observability.hpp).
  std::optional<HeadingObservability> heading;
  Json report;                         ///< the report of docs/conventions.md, as `--report`
  std::optional<AnatomicalAngles> anatomical;  ///< with EstimateOptions::anatomical
};

/// The angles as the table writeAnglesCsv() writes (the CLI's output).
AnglesTable anglesTable(const JointAngles& angles);

/// Everything the estimators can be told; PipelineOptions::method is set by
/// smooth() and filter(). `still_s` is the still start's length (0 = detect).
struct EstimateOptions {
  PipelineOptions pipeline;
  EulerSequence euler;  ///< default xyz
  double still_s = 0.0;
  /// Also the anatomical knee angles (side, pose); still_s is taken from above.
  std::optional<KneeCalibrationOptions> anatomical;
  /// With `anatomical`: gait cycles into the report's `gait` (anatomy/gait_cycles.hpp).
  bool gait = false;
};

/// A given vector (r or an accelerometer bias): three finite components of
/// length at most `max_norm`; throws InputError naming `what` otherwise.
void checkGivenVector(const Vec3& v, const std::string& what, double max_norm, const char* unit);

/// A given still start (`still_s` > 0) must be shorter than the trial;
/// throws InputError (Setting::StaticSeconds) otherwise.
void checkStillStart(double still_s, const ImuTrial& trial);

/// Checks every setting before anything is computed: given r (|r| <= 2 m)
/// and biases (<= 5 m/s^2), both of a pair or neither; the still start, the
/// noise levels, losses, cut-offs, iterations and windows in range. Throws
/// InputError naming the setting. smooth(), filter() and estimate() call it.
void checkEstimateOptions(const EstimateOptions& options);

/// Opt.-algorithm 2 of Weygers et al. 2020: both orientations over all
/// samples at once (Ceres), r and biases from the data unless given.
JointAngles smooth(const ImuTrial& trial, const EstimateOptions& options = {});
/// Filt.-algorithm 1: the causal multiplicative EKF, as `filter --online`;
/// on the whole trial (the default) its calibration is first refined by the
/// smoother's calibration solve (StreamFilterOptions::smoother).
JointAngles filter(const ImuTrial& trial, const EstimateOptions& options = {});
/// smooth() or filter() by options.pipeline.method.
JointAngles estimate(const ImuTrial& trial, const EstimateOptions& options);

/// One joint of a chain's result.
struct ChainJointAngles {
  std::string name, parent, child;  ///< name = "parent-child" (sensor names)
  std::vector<Quat> q;              ///< q_SparentSchild per sample (the parent as sensor 1)
  std::vector<Vec3> angles_deg;     ///< intrinsic Euler angles of q [deg]
  LinkCalibration calibration;      ///< r (parent as r1) and the accelerometer biases its link used
  std::vector<Vec3> sigma_rad;      ///< filter: 1-sigma of q about the parent's axes [rad]; smoother: empty
  /// A knee of ChainKnee: its functional calibration and anatomical angles
  /// (the parent as the femur's sensor, the child as the tibia's).
  std::optional<AnatomicalAngles> anatomical;
};

/// A joint of a chain to give anatomical knee angles (anatomy/knee.hpp): a
/// hinge-like joint whose parent is the proximal segment (a knee: thigh to
/// shank; an elbow: upper arm to forearm).
struct ChainKnee {
  std::string joint;               ///< "parent-child" (sensor names)
  KneeCalibrationOptions options;  ///< side, pose, a given calibration
};

/// What smoothChain() and filterChain() return.
struct ChainAngles {
  std::vector<double> t;                 ///< time [s], one per sample
  std::vector<std::string> sensors;      ///< the trial's sensor names
  std::vector<std::vector<Quat>> q_GS;   ///< per sensor, in one common frame G
  EulerSequence euler;                   ///< the sequence of angles_deg
  std::vector<ChainJointAngles> joints;  ///< in the spec's order (parents first)
  Json report;                           ///< as `smooth|filter CHAIN.csv --report`
};

/// A chain or tree of N sensors, one per segment, smoothed as one problem
/// (chain/chain_estimator.hpp). The trial from readChainCsv(), the joints
/// from parseChain(), readTreeFile() or orderTree().
/// `knees`: joints that also get anatomical angles (each name a joint of
/// `spec`, its options checked before the solve; InputError otherwise).
ChainAngles smoothChain(const ChainTrial& trial, const ChainSpec& spec,
                        const ChainOptions& options = {}, const EulerSequence& euler = {},
                        const std::vector<ChainKnee>& knees = {});

/// The same with the chain filter (one causal filter over all sensors;
/// options.calib_s > 0 calibrates on the trial's first seconds only, as
/// `filter --online`). Two sensors give the two-sensor filter's angles.
ChainAngles filterChain(const ChainTrial& trial, const ChainSpec& spec,
                        const ChainOptions& options = {}, const EulerSequence& euler = {},
                        const std::vector<ChainKnee>& knees = {});

/// Scores each joint of a chain's result against a chain reference
/// (readChainReferenceCsv: one body per sensor, named as the sensor) as
/// evaluateAngles() scores two sensors (evaluation/evaluate.hpp): the joint's
/// parent's body as R1, its child's as R2, the constant misalignments fitted
/// per joint. One entry per joint, in angles.joints' order; empty where the
/// reference has no body for one of the joint's sensors. With `trial` (the
/// chain trial of the result) each joint's reference glitches are found
/// from its two sensors' gyros. options.euler is taken from `angles`. Throws
/// InputError when no joint can be scored, EstimationError when a joint's
/// reference matches fewer than 10 samples.
/// Which joints (parent and child sensor names) `ref` can score: both
/// sensors have a body. Throws InputError naming the reference when none
/// can (evaluateChain calls it; a caller may check before the solve).
std::vector<char> scorableJoints(const ChainReference& ref,
                                 const std::vector<std::pair<std::string, std::string>>& joints);

std::vector<std::optional<Evaluation>> evaluateChain(const ChainAngles& angles,
                                                     const ChainReference& ref,
                                                     const ChainTrial* trial = nullptr,
                                                     const EvaluationOptions& options = {});

/// Runs a StreamFilter over rows read one by one: `emit` gets each batch of
/// angle rows as soon as they are ready (at most two samples behind). A bad
/// row ends the stream after everything before it has been emitted, then its
/// InputError is rethrown; a NaN estimate ends it with EstimationError.
void filterStream(TrialStreamReader& reader, StreamFilter& filter,
                  const std::function<void(const std::vector<AngleRow>&)>& emit);

}  // namespace jointkin
