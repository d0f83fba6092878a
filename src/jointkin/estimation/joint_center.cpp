#include "jointkin/estimation/joint_center.hpp"

#include <ceres/ceres.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <fmt/format.h>
#include <memory>
#include <optional>
#include <random>

#include "jointkin/error.hpp"
#include "jointkin/estimation/joint_center_residuals.hpp"
#include "jointkin/estimation/vector_priors.hpp"
#include "jointkin/log.hpp"
#include "jointkin/math/stats.hpp"
#include "jointkin/model/joint_center_accel.hpp"
#include "jointkin/parallel.hpp"
#include "jointkin/profile.hpp"

namespace jointkin {

namespace {

struct Sample {
  Vec3 a1, a2;
  Mat3 K1, K2;
};

std::unique_ptr<ceres::LossFunction> makeLoss(const std::string& name, double scale) {
  if (name == "huber") return std::make_unique<ceres::HuberLoss>(scale);
  if (name == "cauchy") return std::make_unique<ceres::CauchyLoss>(scale);
  if (name == "none") return nullptr;
  throw InputError::badSetting(Setting::Loss, "unknown loss '" + name + "' (use huber, cauchy or none)");
}

struct Fit {
  Vec3 r1, r2;
  Vec3 b1 = Vec3::Zero(), b2 = Vec3::Zero();
  double initial_cost = 0.0, final_cost = 0.0;
  int iterations = 0;
};

/// One robust fit from a start point; bias_sigma > 0 estimates the
/// accelerometer biases with that prior [m/s^2], else they stay 0; fixed_r
/// holds r1, r2 at the start values.
Fit solve(const std::vector<Sample>& samples, const Fit& start, const std::string& loss,
          double scale, double bias_sigma, bool fixed_r = false) {
  Fit f = start;
  ceres::Problem::Options po;
  po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(po);
  const auto loss_fn = makeLoss(loss, scale);
  for (const auto& s : samples) {
    problem.AddResidualBlock(new NormDifferenceResidual(s.a1, s.K1, s.a2, s.K2), loss_fn.get(),
                             f.r1.data(), f.r2.data(), f.b1.data(), f.b2.data());
  }
  if (fixed_r) {
    problem.SetParameterBlockConstant(f.r1.data());
    problem.SetParameterBlockConstant(f.r2.data());
  }
  if (bias_sigma > 0.0) {
    problem.AddResidualBlock(new ZeroMeanPrior(bias_sigma), nullptr, f.b1.data());
    problem.AddResidualBlock(new ZeroMeanPrior(bias_sigma), nullptr, f.b2.data());
  } else {
    problem.SetParameterBlockConstant(f.b1.data());
    problem.SetParameterBlockConstant(f.b2.data());
  }
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_QR;
  so.max_num_iterations = 100;
  so.function_tolerance = 1e-10;
  so.parameter_tolerance = 1e-10;
  so.gradient_tolerance = 1e-12;
  so.num_threads = 1;
  so.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  f.initial_cost = summary.initial_cost;
  f.final_cost = summary.final_cost;
  f.iterations = static_cast<int>(summary.iterations.size());
  return f;
}

/// |a1 - b1 + K1 r1| - |a2 - b2 + K2 r2| of every sample at a fit [m/s^2].
std::vector<double> normResiduals(const std::vector<Sample>& samples, const Fit& f) {
  std::vector<double> e(samples.size());
  for (std::size_t j = 0; j < samples.size(); ++j) {
    const Sample& q = samples[j];
    e[j] = (q.a1 - f.b1 + q.K1 * f.r1).norm() - (q.a2 - f.b2 + q.K2 * f.r2).norm();
  }
  return e;
}

}  // namespace

double jointCenterResidual(const Vec3& a1, const Vec3& w1, const Vec3& dw1, const Vec3& a2,
                           const Vec3& w2, const Vec3& dw2, const Vec3& r1, const Vec3& r2) {
  return (a1 + leverTerm(w1, dw1, r1)).norm() - (a2 + leverTerm(w2, dw2, r2)).norm();
}

/// The signals of the fit at one low-pass cut-off: specific force and
/// bias-corrected rates low-passed alike (zero-phase, so the link holds for
/// the filtered signals up to the products in [w x]^2), the angular
/// acceleration from the filtered rates; cut-off 0: as measured.
struct Signals {
  Eigen::Matrix3Xd acc1, acc2, w1, w2, dw1, dw2;
  double dt = 0.0;  ///< sample interval [s]
};
Signals signalsAt(const ImuTrial& trial, const PreparedTrial& prep, double cutoff_hz) {
  Signals g;
  g.dt = trial.dt();
  g.acc1 = lowpassZeroPhase(trial.acc1, cutoff_hz, trial.rate_hz);
  g.acc2 = lowpassZeroPhase(trial.acc2, cutoff_hz, trial.rate_hz);
  g.w1 = lowpassZeroPhase(prep.gyr1, cutoff_hz, trial.rate_hz);
  g.w2 = lowpassZeroPhase(prep.gyr2, cutoff_hz, trial.rate_hz);
  g.dw1 = angularAcceleration(g.w1, trial.dt());
  g.dw2 = angularAcceleration(g.w2, trial.dt());
  return g;
}

/// Where the fit finds too little rotation: a hint when a sensor's
/// accelerometer turns more than its rates can have turned it. Within a
/// span, the angle between two directions of the specific force is at most
/// the rotation between them (the integral of |w|) plus what acceleration
/// other than gravity tilts it by. A sensor whose specific force turns by
/// 15 deg or more within a second while its rates there integrate to less
/// than a quarter of that turned much faster than its gyro says: rad/s read
/// as deg/s are 57 times too small (a chain streamed so said "0 moving
/// samples" with no word of the unit; a cycling thigh turns by 18 deg within
/// a second, its rates so read add up to 1.2).
std::string unitHint(const Signals& g) {
  const auto span = static_cast<Eigen::Index>(std::max(2.0, std::round(1.0 / g.dt)));
  for (int i = 0; i < 2; ++i) {
    const Eigen::Matrix3Xd& a = i == 0 ? g.acc1 : g.acc2;
    const Eigen::Matrix3Xd& w = i == 0 ? g.w1 : g.w2;
    if (w.cols() != a.cols()) continue;
    for (Eigen::Index s0 = 0; s0 + 1 < a.cols(); s0 += span / 2) {
      const Eigen::Index s1 = std::min(a.cols(), s0 + span);
      const double n0 = a.col(s0).norm();
      if (!(n0 > 0.0)) continue;
      double turn = 0.0;
      for (Eigen::Index k = s0 + 1; k < s1; ++k) {
        const double n = a.col(k).norm();
        if (n > 0.0) turn = std::max(turn, std::acos(std::clamp(a.col(s0).dot(a.col(k)) / (n0 * n), -1.0, 1.0)));
      }
      const double rates = w.middleCols(s0, s1 - s0).colwise().norm().sum() * g.dt;
      if (turn >= 15.0 * M_PI / 180.0 && rates < 0.25 * turn) {
        return fmt::format(
            "; sensor {}'s accelerometer turns by {:.0f} deg within a second while its rates add up "
            "to {:.1f} deg: a gyro read in the wrong unit (gyr_unit)?",
            i + 1, turn * 180.0 / M_PI, rates * 180.0 / M_PI);
      }
    }
  }
  return "";
}

/// The excited, well-spread samples of the fit.
std::vector<Sample> selectSamples(const Signals& g, const JointCenterOptions& opt,
                                  std::size_t* n_candidates) {
  const Eigen::Index n = g.acc1.cols();
  const Eigen::Matrix3Xd &acc1 = g.acc1, &acc2 = g.acc2, &w1 = g.w1, &w2 = g.w2;
  const Eigen::Matrix3Xd &dw1 = g.dw1, &dw2 = g.dw2;
  // Excitation of a sample: the smaller of |K1|, |K2| (Frobenius). A sample
  // informs r_i only through K_i, so both must be excited. Candidates exceed
  // a quarter of the 75th percentile (relative: slow motions still count) and
  // an absolute floor that noise alone does not reach.
  std::vector<double> excitation(static_cast<std::size_t>(n), 0.0);
  std::vector<Mat3> K1(static_cast<std::size_t>(n)), K2(static_cast<std::size_t>(n));
  for (Eigen::Index k = 2; k + 2 < n; ++k) {
    const auto i = static_cast<std::size_t>(k);
    K1[i] = leverMatrix(w1.col(k), dw1.col(k));
    K2[i] = leverMatrix(w2.col(k), dw2.col(k));
    excitation[i] = std::min(K1[i].norm(), K2[i].norm());
  }
  std::vector<double> sorted = excitation;
  const auto q75 = sorted.begin() + static_cast<std::ptrdiff_t>(sorted.size() * 3 / 4);
  if (!sorted.empty()) std::nth_element(sorted.begin(), q75, sorted.end());
  const double p75 = sorted.empty() ? 0.0 : *q75;
  constexpr double kExcitationFloor = 0.2;  // [rad/s^2]
  const double threshold = std::max(kExcitationFloor, 0.25 * p75);
  std::vector<std::size_t> candidates;
  for (std::size_t i = 0; i < excitation.size(); ++i) {
    if (excitation[i] > threshold) candidates.push_back(i);
  }
  *n_candidates = candidates.size();
  if (candidates.size() < opt.min_samples) {
    throw EstimationError(
        "not enough excitation to estimate the joint centre: " + std::to_string(candidates.size()) +
            " moving samples (at least " + std::to_string(opt.min_samples) +
            " needed); record more movement of both segments, or give the vectors (r1,r2)" +
            unitHint(g),
        Setting::JointCenterVectors);
  }
  // Well spread in time: an even stride over the candidates.
  std::vector<Sample> samples;
  const std::size_t m = std::min(opt.max_samples, candidates.size());
  samples.reserve(m);
  for (std::size_t j = 0; j < m; ++j) {
    const std::size_t i = candidates[j * candidates.size() / m];
    const auto k = static_cast<Eigen::Index>(i);
    samples.push_back({acc1.col(k), acc2.col(k), K1[i], K2[i]});
  }
  return samples;
}

/// The robust fit of r (and the biases) to the samples: stage 1 multi-start
/// (the problem is non-convex) with a generous scale, stage 2 a refit from the
/// best with the robust scale of its residuals. Returns the stage-1 best in
/// *first and the loss scale used in *scale_used.
Fit robustFit(const std::vector<Sample>& samples, const JointCenterOptions& opt, int n_starts_opt,
              Fit* first, double* scale_used, const Fit* warm = nullptr) {
  std::mt19937_64 rng(opt.start_seed);
  std::normal_distribution<double> N(0.0, 1.0);
  constexpr double kStartRadius = 0.2;  // typical |r| on a body segment [m]
  constexpr double kStage1Scale = 1.0;  // [m/s^2]
  const bool fixed = opt.fixed_r1.has_value() && opt.fixed_r2.has_value();
  Fit best;
  best.final_cost = std::numeric_limits<double>::infinity();
  if (fixed) {
    best.r1 = *opt.fixed_r1;
    best.r2 = *opt.fixed_r2;
    best = solve(samples, best, opt.loss, kStage1Scale, 0.0, true);
  }
  // The starts are independent: solved on all cores, the best kept (ties
  // resolved by start index, so the result does not depend on the threads).
  // A warm start (the fit of a neighbouring low-pass) replaces the search.
  const int n_starts = fixed ? 0 : warm ? 1 : std::max(1, n_starts_opt);
  std::vector<Fit> starts(static_cast<std::size_t>(n_starts));
  for (int s = 0; s < n_starts; ++s) {
    Fit& st = starts[static_cast<std::size_t>(s)];
    st.r1 = st.r2 = Vec3::Zero();
    if (warm) {
      st.r1 = warm->r1;
      st.r2 = warm->r2;
    } else if (s > 0) {
      st.r1 = kStartRadius * Vec3(N(rng), N(rng), N(rng)).normalized();
      st.r2 = kStartRadius * Vec3(N(rng), N(rng), N(rng)).normalized();
    }
  }
  std::vector<Fit> fits(starts.size());
  parallelFor(starts.size(), 0, [&](std::size_t i) {
    fits[i] = solve(samples, starts[i], opt.loss, kStage1Scale, 0.0);
  });
  for (int s = 0; s < n_starts; ++s) {
    const Fit& f = fits[static_cast<std::size_t>(s)];
    logger().debug("joint centre start {}: cost {:.6g} after {} iterations", s, f.final_cost,
                  f.iterations);
    if (f.final_cost < best.final_cost) best = f;
  }
  auto residualsAt = [&](const Fit& f) { return normResiduals(samples, f); };
  double scale = opt.loss_scale;
  if (scale <= 0.0) {
    std::vector<double> absres = residualsAt(best);
    for (double& v : absres) v = std::abs(v);
    const double k = opt.loss == "cauchy" ? 2.385 : 1.345;
    scale = std::max(0.01, k * 1.4826 * median(absres));
  }
  *first = best;
  *scale_used = opt.loss == "none" ? 0.0 : scale;
  return solve(samples, best, opt.loss, scale, opt.acc_bias_sigma, fixed);
}

namespace {

/// The joint-centre fit's low-pass chosen from the data. Each candidate
/// cut-off's fit (on its own filtered signals) is scored on one common
/// yardstick: the robust spread (1.4826 x median |e|) of the norm residuals
/// of samples formed at a light low-pass, a quarter of the rate, the same
/// for every candidate. Scoring each candidate on its own filtered residuals
/// would favour the lowest cut-off (it removes noise from the score itself);
/// on the common yardstick, too low a cut-off shows as distortion of K r and
/// too high as the noise-driven shrinkage of r (errors in variables).
/// Records the scores in res.lowpass_scores; `warm` gets the multi-start
/// search's result (unless r is held) for the final fit to start from.
double chooseLowpass(const ImuTrial& trial, const PreparedTrial& prep, const JointCenterOptions& opt,
                     bool fixed, std::optional<Fit>& warm, JointCenterResult& res) {
  double cutoff = -1.0;
  // Enough excitation at all? Tested at 10 Hz (the former fixed cut-off),
  // where gyro noise alone does not pass the excitation floor; throws.
  // The multi-start search runs once, here; every candidate starts from
  // its result (the cut-off moves the minimum, not the basin).
  std::size_t n_check = 0;
  const std::vector<Sample> s10 = selectSamples(signalsAt(trial, prep, 10.0), opt, &n_check);
  Fit first10;
  double sc10 = 0.0;
  if (!fixed) warm = robustFit(s10, opt, opt.starts, &first10, &sc10);
  // At most 20 Hz: the low-pass also keeps gyro noise out of the excitation
  // test and out of the hinge test's weakest direction (measured: with
  // unfiltered 100 Hz gait the hinge goes undetected).
  const double kCandidates[] = {3.0, 4.5, 6.0, 8.0, 11.0, 15.0, 20.0};
  std::size_t n_eval = 0;
  std::vector<Sample> eval;
  try {
    eval = selectSamples(signalsAt(trial, prep, 0.25 * trial.rate_hz), opt, &n_eval);
  } catch (const EstimationError&) {
    // not enough excitation: the fit below says so
  }
  // The candidates are independent: fitted in parallel, scored in order.
  std::vector<double> cands;
  for (double c : kCandidates) {
    if (!eval.empty() && c < 0.4 * trial.rate_hz) cands.push_back(c);
  }
  std::vector<double> scores(cands.size(), -1.0);
  parallelFor(cands.size(), 0, [&](std::size_t k) {
    std::size_t nc = 0;
    std::vector<Sample> train;
    try {
      train = selectSamples(signalsAt(trial, prep, cands[k]), opt, &nc);
    } catch (const EstimationError&) {
      return;  // too little excitation at this cut-off: not a candidate
    }
    Fit first;
    double sc = 0.0;
    const Fit f = robustFit(train, opt, 1, &first, &sc, warm ? &*warm : nullptr);
    std::vector<double> e = normResiduals(eval, f);
    for (double& v : e) v = std::abs(v);
    scores[k] = 1.4826 * median(e);
  });
  double best_score = std::numeric_limits<double>::infinity();
  for (std::size_t k = 0; k < cands.size(); ++k) {
    if (scores[k] < 0.0) continue;
    res.lowpass_scores.emplace_back(cands[k], scores[k]);
    logger().debug("joint centre: low-pass {} Hz: spread {:.4f} m/s^2", cands[k], scores[k]);
    best_score = std::min(best_score, scores[k]);
  }
  for (const auto& [c, score] : res.lowpass_scores) {
    if (score <= best_score && cutoff < 0.0) cutoff = c;
  }
  // Too few excited samples at the light low-pass: 10 Hz (the former fixed
  // cut-off), at which the fit below reports the lack of excitation.
  if (cutoff < 0.0) cutoff = 10.0;
  return cutoff;
}

/// Conditioning of r: the information matrix J^T J of the norm residuals
/// (plus the bias priors), with the biases marginalised out (Schur
/// complement); its eigen-decomposition, largest "singular value" sqrt(eig)
/// first, into res.singular_values and res.weakest_direction.
void rConditioning(const std::vector<Sample>& samples, const Fit& fit,
                   const JointCenterOptions& opt, JointCenterResult& res) {
  const bool with_bias = opt.acc_bias_sigma > 0.0;
  Eigen::Matrix<double, 12, 12> H = Eigen::Matrix<double, 12, 12>::Zero();
  for (const Sample& q : samples) {
    const Vec3 e1 = q.a1 - fit.b1 + q.K1 * fit.r1, e2 = q.a2 - fit.b2 + q.K2 * fit.r2;
    const Eigen::RowVector3d u1 = e1.transpose() / std::max(e1.norm(), 1e-12);
    const Eigen::RowVector3d u2 = e2.transpose() / std::max(e2.norm(), 1e-12);
    Eigen::Matrix<double, 1, 12> j;
    j << u1 * q.K1, -u2 * q.K2, -u1, u2;
    H.noalias() += j.transpose() * j;
  }
  Eigen::Matrix<double, 6, 6> Hr = H.topLeftCorner<6, 6>();
  if (with_bias) {
    Eigen::Matrix<double, 6, 6> Hb = H.bottomRightCorner<6, 6>();
    Hb.diagonal().array() += 1.0 / (opt.acc_bias_sigma * opt.acc_bias_sigma);
    Hr -= H.topRightCorner<6, 6>() * Hb.ldlt().solve(H.bottomLeftCorner<6, 6>());
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> eig(Hr);
  Vec6 sv;
  for (int i = 0; i < 6; ++i) sv[i] = std::sqrt(std::max(0.0, eig.eigenvalues()[5 - i]));
  res.singular_values = sv;
  res.weakest_direction = eig.eigenvectors().col(0);
}

}  // namespace

JointCenterResult estimateJointCenter(const ImuTrial& trial, const PreparedTrial& prep,
                                      const JointCenterOptions& opt) {
  const auto t_start = std::chrono::steady_clock::now();
  const StageTimer timer("joint-centre fit (with its low-pass cross-validation)");
  JointCenterResult res;
  const bool fixed = opt.fixed_r1.has_value() && opt.fixed_r2.has_value();

  // The low-pass: given, off, or chosen from the data (chooseLowpass).
  double cutoff = opt.lowpass_hz;
  std::optional<Fit> warm;
  if (cutoff < 0.0) cutoff = chooseLowpass(trial, prep, opt, fixed, warm, res);
  res.lowpass_hz = cutoff;
  const Signals sig = signalsAt(trial, prep, cutoff);
  std::vector<Sample> samples = selectSamples(sig, opt, &res.candidates);
  res.samples_used = samples.size();
  Fit best;
  double scale = 0.0;
  Fit fit = robustFit(samples, opt, opt.starts, &best, &scale, warm ? &*warm : nullptr);
  res.loss_scale = scale;
  auto residualsAt = [&](const Fit& f) { return normResiduals(samples, f); };
  res.initial_cost = best.initial_cost;
  res.final_cost = fit.final_cost;
  res.iterations = best.iterations + fit.iterations;

  rConditioning(samples, fit, opt, res);
  res.acc_bias1 = fit.b1;
  res.acc_bias2 = fit.b2;
  const double s1 = res.singular_values[0], s5 = res.singular_values[4],
               s6 = res.singular_values[5];
  res.condition_number = s6 > 0.0 ? s1 / s6 : std::numeric_limits<double>::infinity();
  constexpr double kUnobservable = 0.01;  // sigma_5 below 1 % of sigma_1
  if (!fixed && s5 < kUnobservable * s1) {
    throw EstimationError(
        "the joint centre is not determined by this motion: two or more directions are "
        "unobservable (singular values " +
        std::to_string(s5) + ", " + std::to_string(s6) + " against " + std::to_string(s1) +
        "); record movement about more than one axis, or give the vectors (r1,r2)",
        Setting::JointCenterVectors);
  }
  Vec6 r;
  r << fit.r1, fit.r2;
  if (!fixed && s6 < opt.hinge_ratio * s5) {
    res.hinge = true;
    const Vec6 v = res.weakest_direction;
    r -= r.dot(v) * v;  // closest to the sensors along the axis
    res.axis1 = v.head<3>().normalized();
    res.axis2 = v.tail<3>().normalized();
    res.warnings.push_back(
        "near-hinge motion: the joint centre's position along the rotation axis is not "
        "observable; r1, r2 are the points on the axis closest to the sensors");
  }
  res.r1 = r.head<3>();
  res.r2 = r.tail<3>();
  fit.r1 = res.r1;
  fit.r2 = res.r2;
  std::vector<double> e = residualsAt(fit);
  double sum = 0.0;
  for (double v : e) sum += v * v;
  res.rms_residual = std::sqrt(sum / static_cast<double>(e.size()));
  if (res.r1.norm() > 1.0 || res.r2.norm() > 1.0) {
    res.warnings.push_back("a joint-centre vector is longer than 1 m: check the set-up and units");
  }
  res.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  return res;
}

Json jointCenterJson(const JointCenterResult& r) {
  Json v = Json::object();
  v["r1"] = r.r1;
  v["r2"] = r.r2;
  v["rms_residual_m_s2"] = r.rms_residual;
  v["initial_cost"] = r.initial_cost;
  v["final_cost"] = r.final_cost;
  v["iterations"] = r.iterations;
  v["loss_scale_m_s2"] = r.loss_scale;
  v["acc_bias1"] = r.acc_bias1;
  v["acc_bias2"] = r.acc_bias2;
  v["candidates"] = r.candidates;
  v["lowpass_hz"] = r.lowpass_hz;
  if (!r.lowpass_scores.empty()) {
    Json& cv = v["lowpass_cross_validation"];
    cv = Json::array();
    for (const auto& [c, score] : r.lowpass_scores) {
      Json e = Json::object();
      e["cutoff_hz"] = c;
      e["heldout_spread_m_s2"] = score;
      cv.push_back(e);
    }
  }
  v["samples_used"] = r.samples_used;
  Json& c = v["conditioning"];
  c["singular_values"] =
      std::vector<double>(r.singular_values.data(), r.singular_values.data() + 6);
  c["condition_number"] = r.condition_number;
  c["weakest_to_next"] =
      r.singular_values[4] > 0 ? r.singular_values[5] / r.singular_values[4] : 0.0;
  c["weakest_direction"] =
      std::vector<double>(r.weakest_direction.data(), r.weakest_direction.data() + 6);
  c["hinge"] = r.hinge;
  if (r.hinge) {
    c["axis1"] = r.axis1;
    c["axis2"] = r.axis2;
  }
  v["time_s"] = r.time_s;
  v["warnings"] = r.warnings;
  return v;
}

}  // namespace jointkin
