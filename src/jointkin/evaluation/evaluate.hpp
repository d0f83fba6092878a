// jointkin: evaluation against a reference (paper sections IV-B, V-B, V-C).
//
// Constant misalignments (paper eq. 11): the reference bodies R_i are not the
// sensor frames S_i, so with a = q_R1R2[t] (reference) and b = q_S1S2[t]
// (estimate), the unknowns x = q_R1S1 and y = q_R2S2 satisfy
//   a (x) y = x (x) b    <=>    [ -R(b)  L(a) ] [x; y] = 0
// with L, R the left/right quaternion-product matrices. The least-squares
// solution with |x| = |y| = 1 is the eigenvector of sum M^T M (8x8) for the
// smallest eigenvalue, split and normalised (the closed form of Hol's thesis,
// Theorem 4.2). Quaternion signs are made consistent per sample first.
// The reference is then compared in the sensor frames:
//   q_S1S2,ref[t] = q_S1R1 (x) q_R1R2[t] (x) q_R2S2.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "jointkin/io/angles_csv.hpp"
#include "jointkin/io/json_file.hpp"
#include "jointkin/io/reference_csv.hpp"
#include "jointkin/model/imu_trial.hpp"

namespace jointkin {

struct Misalignment {
  Quat q_S1R1 = Quat::Identity(), q_S2R2 = Quat::Identity();
  double residual_rms_deg = 0.0;  ///< rotation angle of a y (x b)* after the fit, RMS
};

/// Fits the constant misalignments from matched samples (valid[k] != 0).
Misalignment estimateMisalignment(const std::vector<Quat>& q_R1R2, const std::vector<Quat>& q_S1S2,
                                  const std::vector<char>& valid);

/// A reference body turning this much between two samples is a glitch [deg].
inline constexpr double kReferenceJumpDeg = 30.0;

/// Reference samples where a body's orientation disagrees with its sensor's
/// gyro: since the last sample found good, the body turned by an angle that
/// differs from the angle the sensor's rates integrate to by more than
/// tol_deg + drift_deg_s x the time since (the rotation angle does not
/// depend on the frame, so the unknown sensor-to-body misalignment does not
/// enter; drift_deg_s allows for an uncorrected gyro bias). Optical tracking
/// glitches (marker swaps) turn a body by tens of degrees between two
/// samples where the gyro saw a fraction of a degree. Measured on the
/// dfjimu sets (50 Hz): on a good reference, at the scoring's time shift,
/// the angles of one step differ by at most 3.7 deg; the glitch samples of
/// 1D_01, 2D_05 and 3D_04 by 5.1-177 deg (docs/algorithms.md).
struct ReferenceGlitches {
  std::vector<std::size_t> samples;  ///< reference sample indices, ascending
  std::vector<double> t;             ///< their times [s]
};
inline constexpr double kReferenceGlitchDeg = 5.0;
/// `time_offset_s`: the trial's time of the reference's t is t + this (the
/// evaluation's time shift: estimate[k + s] against reference[k]). At the
/// wrong shift a quick start or stop of the rotation differs by its rate
/// change x one step (3.8 and 4.1 deg for the two bodies of dfjimu 3D_01,
/// against 2.0 and 2.5 at the shift the scoring finds).
ReferenceGlitches findReferenceGlitches(const Reference& ref, const ImuTrial& trial,
                                        double time_offset_s = 0.0,
                                        double tol_deg = kReferenceGlitchDeg,
                                        double drift_deg_s = 1.0);

struct EvaluationOptions {
  bool align = true;  ///< false: score against conj(q1) q2 of the reference as it is
  /// With the trial at hand (smooth/filter --ref, evaluate --trial): leave
  /// the reference's glitches (findReferenceGlitches) out of the metrics.
  bool drop_reference_glitches = true;
  int max_shift = 5;  ///< search estimate[t + s] against reference[t], |s| <= max_shift
  /// Then refine s within a sample of the best whole one (the estimate
  /// slerped between its samples): for two clocks that do not tick together.
  bool sub_sample_shift = false;
  /// Also fit the clocks' relative rate (implies sub_sample_shift): the
  /// estimate's sample index at reference sample k is k + s + rate (k - m),
  /// m the middle of the estimate, |rate| <= kMaxClockRate. Two free-running
  /// clocks drift apart by their crystals' tolerance (tens of ppm): over
  /// minutes, milliseconds, which a constant shift cannot take out.
  bool clock_rate = false;
  EulerSequence euler;
};

/// The largest relative clock rate EvaluationOptions::clock_rate searches
/// (1000 ppm: ten times a common crystal's tolerance).
inline constexpr double kMaxClockRate = 1e-3;

struct Evaluation {
  Vec3 rmse_deg = Vec3::Zero();  ///< per Euler axis (sequence order)
  double error_rms_deg = 0, error_median_deg = 0, error_max_deg = 0;  ///< error angle
  Vec3 r2 = Vec3::Zero();                                       ///< coefficient of determination
  Vec3 olp_slope = Vec3::Zero(), olp_intercept = Vec3::Zero();  ///< ordinary least products
  int shift = 0;             ///< samples, estimate[t + shift] against reference[t] (rounded)
  double shift_samples = 0;  ///< the same, with EvaluationOptions::sub_sample_shift a fraction
  bool sub_sample = false;   ///< the shift was refined below a sample
  /// With EvaluationOptions::clock_rate: the fitted relative rate (the
  /// estimate's samples per reference sample, minus 1; shift_samples is the
  /// shift at the middle of the estimate).
  std::optional<double> clock_rate;
  std::size_t used = 0;      ///< reference samples in the metrics
  std::size_t occluded = 0;  ///< skipped (NaN or not matched)
  /// Reference samples whose body orientation jumps by more than
  /// kReferenceJumpDeg from the previous sample (tracking glitches); counted
  /// and warned about, not removed.
  std::size_t reference_jumps = 0;
  /// With the trial (the overload below): the reference's glitches found,
  /// and whether they were left out (EvaluationOptions::drop_reference_glitches).
  std::optional<ReferenceGlitches> glitches;
  bool glitches_dropped = false;
  bool aligned = true;
  Misalignment misalignment;
  std::vector<double> t, error_deg;      ///< per used sample
  std::vector<Quat> est_S1S2, ref_S1S2;  ///< per used sample: estimate, aligned reference
};

/// Scores an angles table against a reference. Throws EstimationError when
/// fewer than 10 samples can be matched.
Evaluation evaluateAngles(const AnglesTable& est, const Reference& ref,
                          const EvaluationOptions& options = {});

/// The same with the trial the angles came from: the reference's glitches
/// (findReferenceGlitches at the time shift of a first scoring) are found
/// and, unless options.drop_reference_glitches is false, left out; the
/// result's `glitches` says which.
Evaluation evaluateAngles(const AnglesTable& est, Reference ref, const ImuTrial& trial,
                          const EvaluationOptions& options = {});

/// {"x": v[0], "y": v[1], "z": v[2]} with the keys in the sequence's axis order.
Json axesJson(const Vec3& v, const EulerSequence& euler);

/// {"flexion": v[0], "adduction": v[1], "rotation": v[2]} (kAnatomicalAxes).
Json anatomicalAxesJson(const Vec3& v);

/// Per-sample CSV for plots: t, the Euler angles of the aligned reference and
/// of the estimate, and the error angle [deg].
std::string evaluationCsv(const Evaluation& e, const EulerSequence& euler);

/// The metrics as a short Markdown report (title names the estimate).
std::string evaluationMarkdown(const Evaluation& e, const EulerSequence& euler,
                               const std::string& title);

/// The metrics as the report JSON of docs/conventions.md (rmse_deg, error_angle_deg,
/// r2_coefficient, q_S1R1, q_S2R2, reference samples used, ...).
Json evaluationJson(const Evaluation& e, const EulerSequence& euler);

/// Anatomical angles (flexion, adduction, rotation) against a reference of
/// the same angles, matched by time (nearest sample within half a step).
struct AnatomicalEvaluation {
  Vec3 rmse_deg = Vec3::Zero();            ///< as they are
  Vec3 offset_deg = Vec3::Zero();          ///< mean of estimate - reference
  Vec3 rmse_offset_removed_deg = Vec3::Zero();  ///< after removing that constant offset
  Vec3 max_abs_deg = Vec3::Zero();
  Vec3 reference_range_deg = Vec3::Zero();  ///< max - min of the reference
  /// With the adduction's and rotation's signs turned, as the other knee's
  /// angles are (the flexion's as it is).
  Vec3 rmse_other_side_deg = Vec3::Zero();
  /// Set when the other side's signs fit the reference far better (the
  /// estimate's side is probably not the reference's leg): what to check.
  std::string side_warning;
  std::size_t used = 0;
};

/// A reference of anatomical angles: t, flexion_deg, adduction_deg,
/// rotation_deg (by name; e.g. `jointkin simulate`'s PREFIX_truth.csv).
struct AnatomicalReference {
  std::vector<double> t;
  std::vector<Vec3> angles_deg;
  std::string source;  ///< the file, for messages
};
AnatomicalReference readAnatomicalCsv(const std::string& path);

/// Throws EstimationError when the angles table has no anatomical columns or
/// fewer than 10 samples match.
AnatomicalEvaluation evaluateAnatomical(const AnglesTable& est, const AnatomicalReference& ref);
Json anatomicalEvaluationJson(const AnatomicalEvaluation& e);

}  // namespace jointkin
