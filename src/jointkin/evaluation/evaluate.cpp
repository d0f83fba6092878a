#include "jointkin/evaluation/evaluate.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>

#include "jointkin/error.hpp"
#include "jointkin/io/output_file.hpp"
#include "jointkin/io/text_file.hpp"
#include "jointkin/math/stats.hpp"

namespace jointkin {

namespace {

using Mat4 = Eigen::Matrix4d;
using Vec4 = Eigen::Vector4d;

Vec4 wxyz(const Quat& q) { return Vec4(q.w(), q.x(), q.y(), q.z()); }
Quat fromWxyz(const Vec4& v) { return Quat(v[0], v[1], v[2], v[3]); }

/// L(p) q = p (x) q, w-first.
Mat4 leftMatrix(const Quat& p) {
  Mat4 L;
  L << p.w(), -p.x(), -p.y(), -p.z(),  //
      p.x(), p.w(), -p.z(), p.y(),     //
      p.y(), p.z(), p.w(), -p.x(),     //
      p.z(), -p.y(), p.x(), p.w();
  return L;
}

/// R(q) p = p (x) q, w-first.
Mat4 rightMatrix(const Quat& q) {
  Mat4 R;
  R << q.w(), -q.x(), -q.y(), -q.z(),  //
      q.x(), q.w(), q.z(), -q.y(),     //
      q.y(), -q.z(), q.w(), q.x(),     //
      q.z(), q.y(), -q.x(), q.w();
  return R;
}

double wrapDeg(double d) {
  while (d > 180.0) d -= 360.0;
  while (d < -180.0) d += 360.0;
  return d;
}

}  // namespace

Misalignment estimateMisalignment(const std::vector<Quat>& a, const std::vector<Quat>& b,
                                  const std::vector<char>& valid) {
  Quat x = Quat::Identity(), y = Quat::Identity();
  for (std::size_t k = 0; k < a.size(); ++k) {
    if (valid[k]) {
      y = a[k].conjugate() * b[k];  // exact at the first sample with x = I
      break;
    }
  }
  // Sign consistency and the fit, repeated until the signs settle.
  for (int pass = 0; pass < 4; ++pass) {
    Eigen::Matrix<double, 8, 8> A = Eigen::Matrix<double, 8, 8>::Zero();
    for (std::size_t k = 0; k < a.size(); ++k) {
      if (!valid[k]) continue;
      const Quat lhs = a[k] * y, rhs = x * b[k];
      const double s = wxyz(lhs).dot(wxyz(rhs)) < 0.0 ? -1.0 : 1.0;
      Eigen::Matrix<double, 4, 8> M;
      M << -rightMatrix(b[k]), s * leftMatrix(a[k]);
      A.noalias() += M.transpose() * M;
    }
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 8, 8>> eig(A);
    const Eigen::Matrix<double, 8, 1> z = eig.eigenvectors().col(0);
    x = fromWxyz(z.head<4>()).normalized();
    y = fromWxyz(z.tail<4>()).normalized();
  }
  Misalignment m;
  m.q_S1R1 = positiveW(x.conjugate());
  m.q_S2R2 = positiveW(y.conjugate());
  double sum = 0.0;
  std::size_t n = 0;
  for (std::size_t k = 0; k < a.size(); ++k) {
    if (!valid[k]) continue;
    const double e = rotationAngle(a[k] * y, x * b[k]) * kDegPerRad;
    sum += e * e;
    ++n;
  }
  m.residual_rms_deg = n ? std::sqrt(sum / static_cast<double>(n)) : 0.0;
  return m;
}

namespace {

/// Golden-section search of a function unimodal on [lo, hi]: the argument
/// of its least value, to within tol.
template <class F>
double goldenSection(F&& f, double lo, double hi, double tol) {
  const double g = 0.5 * (std::sqrt(5.0) - 1.0);
  double x1 = hi - g * (hi - lo), x2 = lo + g * (hi - lo), f1 = f(x1), f2 = f(x2);
  for (int it = 0; it < 60 && hi - lo > tol; ++it) {
    if (f1 < f2) {
      hi = x2, x2 = x1, f2 = f1, x1 = hi - g * (hi - lo), f1 = f(x1);
    } else {
      lo = x1, x1 = x2, f1 = f2, x2 = lo + g * (hi - lo), f2 = f(x2);
    }
  }
  return f1 < f2 ? x1 : x2;
}

/// The metrics with the estimate `shift` samples after the reference
/// (estimate[k + shift] against reference[k]; a fractional shift slerps
/// between the estimate's samples); with a clock `rate`, estimate
/// [k + shift + rate (k - n/2)]. used < 10: too few pairs.
Evaluation scoreAtShift(const AnglesTable& est, const std::vector<Quat>& q_R1R2,
                        const std::vector<char>& matched, double shift,
                        const EvaluationOptions& opt, double rate = 0.0) {
  const std::size_t n = est.t.size();
  const double mid = 0.5 * static_cast<double>(n);
  // Pairs (reference k, estimate k + shift).
  std::vector<Quat> a, b;
  std::vector<char> valid;
  std::vector<double> t;
  for (std::size_t k = 0; k < n; ++k) {
    const double at = shift + rate * (static_cast<double>(k) - mid);
    const double whole = std::floor(at), frac = at - whole;
    const long j = static_cast<long>(k) + static_cast<long>(whole);
    if (j < 0 || j >= static_cast<long>(n) || (frac > 0.0 && j + 1 >= static_cast<long>(n))) continue;
    a.push_back(q_R1R2[k]);
    const Quat& q0 = est.q_S1S2[static_cast<std::size_t>(j)];
    b.push_back(frac > 0.0 ? q0.slerp(frac, est.q_S1S2[static_cast<std::size_t>(j + 1)]) : q0);
    valid.push_back(matched[k]);
    t.push_back(est.t[k]);
  }
  Evaluation e;
  e.shift = static_cast<int>(std::lround(shift));
  e.shift_samples = shift;
  if (rate != 0.0) e.clock_rate = rate;
  e.aligned = opt.align;
  const std::size_t used = static_cast<std::size_t>(std::count(valid.begin(), valid.end(), 1));
  e.used = used;
  e.occluded = n - used;
  if (used < 10) return e;
  if (opt.align) e.misalignment = estimateMisalignment(a, b, valid);
  const Quat x = e.misalignment.q_S1R1, y = e.misalignment.q_S2R2.conjugate();
  double sum = 0;
  Eigen::Matrix3Xd ea(3, static_cast<Eigen::Index>(used)), er(3, static_cast<Eigen::Index>(used));
  Eigen::Index c = 0;
  for (std::size_t k = 0; k < a.size(); ++k) {
    if (!valid[k]) continue;
    const Quat ref_s = x * a[k] * y;  // q_S1R1 q_R1R2 q_R2S2
    const double err = rotationAngle(ref_s, b[k]) * kDegPerRad;
    e.error_deg.push_back(err);
    e.t.push_back(t[k]);
    e.est_S1S2.push_back(b[k]);
    e.ref_S1S2.push_back(ref_s);
    sum += err * err;
    ea.col(c) = eulerDegrees(b[k], opt.euler);
    er.col(c) = eulerDegrees(ref_s, opt.euler);
    ++c;
  }
  e.error_rms_deg = std::sqrt(sum / static_cast<double>(used));
  e.error_median_deg = median(e.error_deg);
  e.error_max_deg = *std::max_element(e.error_deg.begin(), e.error_deg.end());
  for (int ax = 0; ax < 3; ++ax) {
    // Differences wrapped to +-180 deg; the reference's angles made
    // continuous around the estimate's for the regression.
    Eigen::VectorXd est_a = ea.row(ax).transpose(), ref_a = er.row(ax).transpose();
    for (Eigen::Index i = 0; i < est_a.size(); ++i) ref_a[i] = est_a[i] - wrapDeg(est_a[i] - ref_a[i]);
    const Eigen::VectorXd d = est_a - ref_a;
    e.rmse_deg[ax] = std::sqrt(d.squaredNorm() / static_cast<double>(d.size()));
    const double mr = ref_a.mean(), me = est_a.mean();
    const double ss_tot = (ref_a.array() - mr).square().sum();
    e.r2[ax] = ss_tot > 0 ? 1.0 - d.squaredNorm() / ss_tot : 0.0;
    const double sr = std::sqrt(ss_tot), se = std::sqrt((est_a.array() - me).square().sum());
    const double cov = ((ref_a.array() - mr) * (est_a.array() - me)).sum();
    e.olp_slope[ax] = sr > 0 ? std::copysign(se / sr, cov) : 0.0;
    e.olp_intercept[ax] = me - e.olp_slope[ax] * mr;
  }
  return e;
}

}  // namespace

Evaluation evaluateAngles(const AnglesTable& est, const Reference& ref,
                          const EvaluationOptions& opt) {
  // An estimate with NaN rows scored 0 deg (a perfect score), zeros 180 deg.
  for (std::size_t k = 0; k < est.q_S1S2.size(); ++k) {
    if (const std::string why = quaternionProblem(est.q_S1S2[k]); !why.empty()) {
      throw InputError("the estimate", 0, 0,
                       "sample " + std::to_string(k) + " (t = " + shortNumber(est.t[k]) + " s): " + why);
    }
  }
  // The reference must overlap the estimate in time, at a comparable rate: a
  // time column in other units (ms) or another recording gave an R^2 of
  // -1e28, not an answer.
  auto medianStep = [](const std::vector<double>& t) {
    std::vector<double> d;
    for (std::size_t k = 1; k < t.size(); ++k) d.push_back(t[k] - t[k - 1]);
    return median(std::move(d));
  };
  if (est.t.size() > 1 && ref.t.size() > 1) {
    const double e0 = est.t.front(), e1 = est.t.back(), r0 = ref.t.front(), r1 = ref.t.back();
    const std::string spans = "the reference spans " + shortNumber(r0) + " to " +
                              shortNumber(r1) + " s, the estimate " + shortNumber(e0) + " to " +
                              shortNumber(e1) + " s";
    if (!(std::min(e1, r1) > std::max(e0, r0))) {
      throw InputError(ref.source, 0, 0,
                       "the reference does not overlap the estimate in time (" + spans +
                           "): another recording, or a time column not in seconds?");
    }
    const double ratio = medianStep(ref.t) / medianStep(est.t);
    if (!(ratio < 100.0 && ratio > 0.01)) {
      throw InputError(ref.source, 0, 0,
                       "the reference's time step is " + shortNumber(ratio) +
                           " times the estimate's (" + spans +
                           "): is one time column not in seconds?");
    }
  }
  std::vector<char> matched;
  const std::vector<Quat> q_R1R2 = referenceRelativeAt(ref, est.t, matched);
  Evaluation best;
  double best_rms = std::numeric_limits<double>::infinity();
  for (int s = -opt.max_shift; s <= opt.max_shift; ++s) {
    Evaluation e = scoreAtShift(est, q_R1R2, matched, s, opt);
    if (e.used < 10 || e.error_rms_deg >= best_rms) continue;
    best_rms = e.error_rms_deg;
    best = std::move(e);
  }
  if ((opt.sub_sample_shift || opt.clock_rate) && std::isfinite(best_rms)) {
    // Golden-section search of the shift within a sample of the best whole
    // one (the RMS error is smooth in it where the motion is): two clocks
    // rarely tick together, and at 50 Hz a 5-ms offset costs 1.5 deg at
    // 300 deg/s. With the clocks' rate: the rate and the shift at the
    // middle (nearly independent there) by turns.
    auto rms = [&](double shift, double rate) {
      const Evaluation e = scoreAtShift(est, q_R1R2, matched, shift, opt, rate);
      return e.used < 10 ? std::numeric_limits<double>::infinity() : e.error_rms_deg;
    };
    double shift = best.shift, rate = 0.0;
    shift = goldenSection([&](double x) { return rms(x, rate); }, shift - 1.0, shift + 1.0, 1e-3);
    if (opt.clock_rate) {
      const double m = 0.5 * static_cast<double>(est.t.size());
      for (int round = 0; round < 4; ++round) {
        const double r0 = rate;
        rate = goldenSection([&](double x) { return rms(shift, x); }, -kMaxClockRate, kMaxClockRate,
                             2e-3 / std::max(m, 1.0));
        shift = goldenSection([&](double x) { return rms(x, rate); }, shift - 0.5, shift + 0.5, 1e-3);
        if (std::abs(rate - r0) * m < 2e-3) break;
      }
    }
    Evaluation e = scoreAtShift(est, q_R1R2, matched, shift, opt, rate);
    if (e.used >= 10 && e.error_rms_deg < best_rms) {
      best_rms = e.error_rms_deg;
      best = std::move(e);
    }
    best.sub_sample = true;
    if (opt.clock_rate && !best.clock_rate) best.clock_rate = 0.0;
  }
  for (std::size_t k = 1; k < ref.size(); ++k) {
    if (!ref.valid[k] || !ref.valid[k - 1]) continue;
    const double j = std::max(rotationAngle(ref.q_BR1[k], ref.q_BR1[k - 1]),
                              rotationAngle(ref.q_BR2[k], ref.q_BR2[k - 1])) *
                     kDegPerRad;
    if (j > kReferenceJumpDeg) ++best.reference_jumps;
  }
  if (!std::isfinite(best_rms)) {
    throw EstimationError("fewer than 10 samples of the estimate match the reference " +
                          ref.source + " in time");
  }
  return best;
}

ReferenceGlitches findReferenceGlitches(const Reference& ref, const ImuTrial& trial,
                                        double time_offset_s, double tol_deg, double drift_deg_s) {
  ReferenceGlitches out;
  const std::size_t n = trial.size();
  if (n < 2 || ref.size() < 2) return out;
  std::vector<char> bad(ref.size(), 0);
  for (int body = 0; body < 2; ++body) {
    const std::vector<Quat>& q = body == 0 ? ref.q_BR1 : ref.q_BR2;
    const Eigen::Matrix3Xd& gyr = body == 0 ? trial.gyr1 : trial.gyr2;
    std::size_t anchor = ref.size();  // last good sample (none yet)
    Quat turned = Quat::Identity();   // the gyro's rotation since the anchor
    std::size_t i = 0;                // trial sample at or before the reference time
    double t_prev = 0.0;
    for (std::size_t k = 0; k < ref.size(); ++k) {
      const double tk = ref.t[k] + time_offset_s;
      if (!ref.valid[k] || tk < trial.t.front() || tk > trial.t.back()) {
        anchor = ref.size();  // an occlusion or no data: start again after it
        continue;
      }
      if (anchor == ref.size()) {
        anchor = k;
        turned = Quat::Identity();
        t_prev = tk;
        while (i + 1 < n && trial.t[i + 1] <= tk) ++i;
        continue;
      }
      // The rates from t_prev to tk, piecewise constant per trial sample.
      double t = t_prev;
      while (t < tk) {
        while (i + 1 < n && trial.t[i + 1] <= t) ++i;
        const double t_end = i + 1 < n ? std::min(tk, trial.t[i + 1]) : tk;
        turned = (turned * quatExp(Vec3(gyr.col(static_cast<Eigen::Index>(i))) * (t_end - t))).normalized();
        if (t_end <= t) break;
        t = t_end;
      }
      t_prev = tk;
      const double body_deg = rotationAngle(q[anchor], q[k]) * kDegPerRad;
      const double gyro_deg = rotationAngle(turned, Quat::Identity()) * kDegPerRad;
      if (std::abs(body_deg - gyro_deg) > tol_deg + drift_deg_s * (ref.t[k] - ref.t[anchor])) {
        bad[k] = 1;
      } else {
        anchor = k;
        turned = Quat::Identity();
      }
    }
  }
  for (std::size_t k = 0; k < bad.size(); ++k) {
    if (!bad[k]) continue;
    out.samples.push_back(k);
    out.t.push_back(ref.t[k]);
  }
  return out;
}

Evaluation evaluateAngles(const AnglesTable& est, Reference ref, const ImuTrial& trial,
                          const EvaluationOptions& options) {
  const double dt = est.t.size() > 1 ? (est.t.back() - est.t.front()) / static_cast<double>(est.t.size() - 1) : 0.0;
  // The glitches at the shift of a first scoring (without the clocks' rate:
  // their tolerance is degrees, the drift's error a fraction of one).
  EvaluationOptions first = options;
  first.clock_rate = false;
  ReferenceGlitches g = findReferenceGlitches(ref, trial, evaluateAngles(est, ref, first).shift_samples * dt);
  if (options.drop_reference_glitches) {
    for (const std::size_t k : g.samples) ref.valid[k] = 0;
  }
  Evaluation e = evaluateAngles(est, ref, options);
  e.glitches = std::move(g);
  e.glitches_dropped = options.drop_reference_glitches;
  return e;
}

Json axesJson(const Vec3& x, const EulerSequence& euler) {
  Json o = Json::object();
  for (int k = 0; k < 3; ++k) o[std::string(1, static_cast<char>('x' + euler.axes[k]))] = x[k];
  return o;
}

Json anatomicalAxesJson(const Vec3& x) {
  Json o = Json::object();
  for (int k = 0; k < 3; ++k) o[kAnatomicalAxes[k]] = x[k];
  return o;
}

std::string evaluationCsv(const Evaluation& e, const EulerSequence& euler) {
  std::string out = "t";
  for (const char* who : {"ref", "est"}) {
    for (int a : euler.axes) out += std::string(",") + who + "_angle_" + char('x' + a) + "_deg";
  }
  out += ",error_deg\n";
  for (std::size_t k = 0; k < e.t.size(); ++k) {
    appendNumber(out, e.t[k], 12);
    for (const Quat* q : {&e.ref_S1S2[k], &e.est_S1S2[k]}) {
      const Vec3 a = eulerDegrees(*q, euler);
      for (int i = 0; i < 3; ++i) {
        out += ',';
        appendNumber(out, a[i], 8);
      }
    }
    out += ',';
    appendNumber(out, e.error_deg[k], 6);
    out += '\n';
  }
  return out;
}

std::string evaluationMarkdown(const Evaluation& e, const EulerSequence& euler,
                               const std::string& title) {
  char buf[256];
  std::string out = "# Evaluation: " + title + "\n\n";
  std::snprintf(buf, sizeof buf,
                "%s; %zu reference samples used, %zu skipped; time shift %d samples.\n\n",
                e.aligned ? "Aligned (constant misalignments removed, paper eq. 11)"
                          : "Not aligned (raw reference)",
                e.used, e.occluded, e.shift);
  out += buf;
  std::snprintf(buf, sizeof buf, "Error angle: %.3f deg RMS, %.3f median, %.3f max.\n\n",
                e.error_rms_deg, e.error_median_deg, e.error_max_deg);
  out += buf;
  out += "| axis | RMSE deg | R^2 | OLP slope | OLP intercept deg |\n|---|---|---|---|---|\n";
  for (int k = 0; k < 3; ++k) {
    std::snprintf(buf, sizeof buf, "| %c | %.3f | %.5f | %.4f | %.3f |\n",
                  static_cast<char>('x' + euler.axes[k]), e.rmse_deg[k], e.r2[k], e.olp_slope[k],
                  e.olp_intercept[k]);
    out += buf;
  }
  if (e.aligned) {
    const auto q1 = quatToWxyz(e.misalignment.q_S1R1), q2 = quatToWxyz(e.misalignment.q_S2R2);
    std::snprintf(buf, sizeof buf,
                  "\nMisalignments: q_S1R1 = [%.5f, %.5f, %.5f, %.5f] (%.2f deg), q_S2R2 = "
                  "[%.5f, %.5f, %.5f, %.5f] (%.2f deg); fit residual %.3f deg RMS.\n",
                  q1[0], q1[1], q1[2], q1[3],
                  rotationAngle(e.misalignment.q_S1R1, Quat::Identity()) * kDegPerRad, q2[0], q2[1],
                  q2[2], q2[3], rotationAngle(e.misalignment.q_S2R2, Quat::Identity()) * kDegPerRad,
                  e.misalignment.residual_rms_deg);
    out += buf;
  }
  return out;
}

Json evaluationJson(const Evaluation& e, const EulerSequence& euler) {
  Json v = Json::object();
  v["aligned"] = e.aligned;
  v["rmse_deg"] = axesJson(e.rmse_deg, euler);
  Json& ea = v["error_angle_deg"];
  ea["rms"] = e.error_rms_deg;
  ea["median"] = e.error_median_deg;
  ea["max"] = e.error_max_deg;
  v["r2_coefficient"] = axesJson(e.r2, euler);
  v["olp_slope"] = axesJson(e.olp_slope, euler);
  v["olp_intercept_deg"] = axesJson(e.olp_intercept, euler);
  v["q_S1R1"] = json::quat(e.misalignment.q_S1R1);
  v["q_S2R2"] = json::quat(e.misalignment.q_S2R2);
  v["misalignment_deg"] =
      std::vector<double>{rotationAngle(e.misalignment.q_S1R1, Quat::Identity()) * kDegPerRad,
                          rotationAngle(e.misalignment.q_S2R2, Quat::Identity()) * kDegPerRad};
  v["alignment_residual_rms_deg"] = e.misalignment.residual_rms_deg;
  v["time_shift_samples"] = e.shift;
  if (e.sub_sample) v["time_shift_sub_sample"] = e.shift_samples;
  if (e.clock_rate) v["clock_rate_ppm"] = *e.clock_rate * 1e6;
  v["reference_samples_used"] = e.used;
  v["reference_samples_skipped"] = e.occluded;
  v["reference_jumps"] = e.reference_jumps;
  if (e.glitches) {
    Json& g = v["reference_glitches"];
    g["samples"] = e.glitches->samples.size();
    g["t_s"] = e.glitches->t;
    g["dropped"] = e.glitches_dropped;
    g["tolerance_deg"] = kReferenceGlitchDeg;
  }
  return v;
}

AnatomicalReference readAnatomicalCsv(const std::string& path) {
  std::ifstream in = openInputFile(path);
  long n = 0;
  const std::vector<std::string> names = readHeaderFields(in, n, path);
  if (names.empty()) throw InputError(path, 0, 0, "empty file: no header");
  const std::vector<const char*> need = {"t", "flexion_deg", "adduction_deg", "rotation_deg"};
  const std::vector<std::size_t> idx = requiredColumns(names, need, path, n);
  AnatomicalReference ref;
  std::string line;
  std::vector<std::string_view> f;
  while (nextContentLine(in, line, n, path)) {
    splitFieldViews(line, ',', f);
    double v[4];
    for (int k = 0; k < 4; ++k) {
      if (idx[k] >= f.size()) throw InputError(path, n, static_cast<long>(f.size()) + 1, "truncated row");
      const auto& c = f[idx[k]];
      v[k] = parseFiniteCell(c.data(), c.data() + c.size(), need[k], path, n,
                             static_cast<long>(idx[k]) + 1);
    }
    ref.t.push_back(v[0]);
    ref.angles_deg.emplace_back(v[1], v[2], v[3]);
  }
  if (ref.t.empty()) throw InputError(path, n, 0, "no data rows after the header");
  ref.source = path;
  return ref;
}

AnatomicalEvaluation evaluateAnatomical(const AnglesTable& est, const AnatomicalReference& ref) {
  if (est.anatomical_deg.empty()) {
    throw EstimationError("the angles have no anatomical columns (flexion_deg, adduction_deg, rotation_deg)");
  }
  AnatomicalEvaluation e;
  const double dt = est.t.size() > 1 ? (est.t.back() - est.t.front()) / static_cast<double>(est.t.size() - 1) : 1.0;
  std::vector<Vec3> d, other;
  Vec3 lo = Vec3::Constant(1e300), hi = Vec3::Constant(-1e300);
  std::size_t j = 0;
  for (std::size_t k = 0; k < ref.t.size(); ++k) {
    while (j + 1 < est.t.size() && std::abs(est.t[j + 1] - ref.t[k]) <= std::abs(est.t[j] - ref.t[k])) ++j;
    if (std::abs(est.t[j] - ref.t[k]) > 0.5 * dt + 1e-9) continue;
    Vec3 diff = est.anatomical_deg[j] - ref.angles_deg[k];
    const Vec3 mirrored(est.anatomical_deg[j][0], -est.anatomical_deg[j][1], -est.anatomical_deg[j][2]);
    Vec3 diff_other = mirrored - ref.angles_deg[k];
    for (int a = 0; a < 3; ++a) {
      diff[a] = std::remainder(diff[a], 360.0);
      diff_other[a] = std::remainder(diff_other[a], 360.0);
    }
    d.push_back(diff);
    other.push_back(diff_other);
    lo = lo.cwiseMin(ref.angles_deg[k]);
    hi = hi.cwiseMax(ref.angles_deg[k]);
  }
  e.used = d.size();
  if (e.used < 10) {
    // As plain evaluate: the reference that does not fit, and both spans.
    const std::string spans = ref.t.empty() || est.t.empty() ? std::string() :
        ": the reference spans " + shortNumber(ref.t.front()) + " to " + shortNumber(ref.t.back()) +
        " s, the angles " + shortNumber(est.t.front()) + " to " + shortNumber(est.t.back()) + " s";
    throw InputError(ref.source.empty() ? "the reference" : ref.source, 0, 0,
                     "only " + std::to_string(e.used) +
                         " of its samples match the angles in time" + spans);
  }
  Vec3 sum = Vec3::Zero(), sq = Vec3::Zero(), sq_other = Vec3::Zero();
  for (std::size_t i = 0; i < d.size(); ++i) {
    const Vec3& v = d[i];
    sum += v;
    sq += v.cwiseAbs2();
    e.max_abs_deg = e.max_abs_deg.cwiseMax(v.cwiseAbs());
    sq_other += other[i].cwiseAbs2();
  }
  const double m = static_cast<double>(e.used);
  e.offset_deg = sum / m;
  e.rmse_deg = (sq / m).cwiseSqrt();
  e.rmse_offset_removed_deg = (sq / m - e.offset_deg.cwiseAbs2()).cwiseMax(0.0).cwiseSqrt();
  e.reference_range_deg = hi - lo;
  e.rmse_other_side_deg = (sq_other / m).cwiseSqrt();
  // The other knee's angles are this one's with the adduction and rotation
  // turned (conventions.md, Anatomical knee angles): a reference of the
  // other leg fits the turned signs, however good the estimate. Flagged
  // where they fit at least twice as well and by a degree or more (the
  // simulated left leg given --side right: 5.19 -> 0.11 deg RMS over both).
  const double direct = std::sqrt(0.5 * (e.rmse_deg[1] * e.rmse_deg[1] + e.rmse_deg[2] * e.rmse_deg[2]));
  const double turned = std::sqrt(0.5 * (e.rmse_other_side_deg[1] * e.rmse_other_side_deg[1] +
                                         e.rmse_other_side_deg[2] * e.rmse_other_side_deg[2]));
  if (turned < 0.5 * direct && direct - turned >= 1.0) {
    e.side_warning = "the adduction and rotation fit the reference far better with their signs "
                     "turned (RMS " + shortNumber(std::round(100.0 * turned) / 100.0) + " against " +
                     shortNumber(std::round(100.0 * direct) / 100.0) +
                     " deg), as the other knee's angles are: was the estimate's side the "
                     "reference's leg (side)?";
  }
  return e;
}

Json anatomicalEvaluationJson(const AnatomicalEvaluation& e) {
  const auto three = anatomicalAxesJson;
  Json v = Json::object();
  v["rmse_deg"] = three(e.rmse_deg);
  v["offset_deg"] = three(e.offset_deg);
  v["rmse_offset_removed_deg"] = three(e.rmse_offset_removed_deg);
  v["max_abs_error_deg"] = three(e.max_abs_deg);
  v["reference_range_deg"] = three(e.reference_range_deg);
  v["rmse_other_side_deg"] = three(e.rmse_other_side_deg);
  v["samples"] = e.used;
  if (!e.side_warning.empty()) v["warnings"] = std::vector<std::string>{e.side_warning};
  return v;
}

}  // namespace jointkin
