#include "jointkin/estimation/smoother.hpp"

#include <ceres/ceres.h>

#include <algorithm>
#include <chrono>
#include <deque>
#include <Eigen/Eigenvalues>
#include <thread>

#include "jointkin/error.hpp"
#include "jointkin/estimation/smoother_residuals.hpp"
#include "jointkin/io/text_file.hpp"
#include "jointkin/log.hpp"
#include "jointkin/math/stats.hpp"
#include "jointkin/parallel.hpp"

namespace jointkin {

namespace {

/// Logs every iteration at info level (cost, step, largest angle change,
/// time) and stops the solve on what matters:
///  - the relative orientations changed by less than `angle_deg` RMS over the
///    samples (and none by more than ten times that) in the iteration, and
///    the calibration (r, biases) moved by less than 0.1 mm and 1e-3 m/s^2; or
///  - a successful iteration lowered the cost (1/2 chi^2 of the whitened
///    residuals) by less than `min_decrease`: a log-likelihood gain below one
///    unit moves the estimate by far less than its own uncertainty.
/// Needs Solver::Options::update_state_every_iteration (it reads the state).
class ProgressMonitor final : public ceres::IterationCallback {
 public:
  ProgressMonitor(const std::vector<double>& x, const double* calib, double min_decrease,
                  double max_angle_deg, std::string label)
      : x_(x),
        calib_(calib),
        min_decrease_(min_decrease),
        max_angle_deg_(max_angle_deg),
        label_(std::move(label)),
        prev_(relative()) {
    if (calib_) prev_calib_.assign(calib_, calib_ + 12);
  }
  ceres::CallbackReturnType operator()(const ceres::IterationSummary& s) override {
    double change = 0.0, sum2 = 0.0, dr = 0.0, db = 0.0;
    if (s.iteration > 0 && s.step_is_successful) {
      std::vector<Quat> now = relative();
      for (std::size_t k = 0; k < now.size(); ++k) {
        const double d = std::abs(now[k].dot(prev_[k]));
        const double a = 2.0 * std::acos(std::min(1.0, d));
        change = std::max(change, a);
        sum2 += a * a;
      }
      rms_change_deg_ = std::sqrt(sum2 / static_cast<double>(std::max<std::size_t>(1, now.size()))) /
                        kRadPerDeg;
      prev_ = std::move(now);
      if (calib_) {
        for (int i = 0; i < 6; ++i) dr = std::max(dr, std::abs(calib_[i] - prev_calib_[i]));
        for (int i = 6; i < 12; ++i) db = std::max(db, std::abs(calib_[i] - prev_calib_[i]));
        prev_calib_.assign(calib_, calib_ + 12);
      }
      last_change_deg_ = change / kRadPerDeg;
    }
    logger().info(
        "smoother{}: iteration {:2d}: cost {:.6e}, change {:+.3e}, step {:.2e}, angle change "
        "rms {:.4f} max {:.4f} deg, {:.3f} s",
        label_, s.iteration, s.cost, -s.cost_change, s.step_norm, rms_change_deg_,
        last_change_deg_, s.cumulative_time_in_seconds);
    if (s.iteration > 0 && s.step_is_successful) {
      if (rms_change_deg_ < max_angle_deg_ && last_change_deg_ < 10.0 * max_angle_deg_ &&
          dr < 1e-4 && db < 1e-3) {
        reason_ = "the angles changed by " + shortNumber(rms_change_deg_) + " deg RMS (at most " +
                  shortNumber(last_change_deg_) + " deg) in the last iteration";
        return ceres::SOLVER_TERMINATE_SUCCESSFULLY;
      }
      if (s.cost_change < min_decrease_) {
        reason_ = "cost decrease below " + shortNumber(min_decrease_) +
                  " (1/2 chi^2 units) in the last iteration";
        return ceres::SOLVER_TERMINATE_SUCCESSFULLY;
      }
    }
    return ceres::SOLVER_CONTINUE;
  }
  const std::string& reason() const { return reason_; }
  double lastChangeDeg() const { return last_change_deg_; }

 private:
  std::vector<Quat> relative() const {
    std::vector<Quat> out(x_.size() / 8);
    for (std::size_t k = 0; k < out.size(); ++k) {
      out[k] = quatFromWxyz(&x_[8 * k]).conjugate() * quatFromWxyz(&x_[8 * k + 4]);
    }
    return out;
  }
  const std::vector<double>& x_;
  const double* calib_;
  const double min_decrease_, max_angle_deg_;
  const std::string label_;
  std::vector<Quat> prev_;
  std::vector<double> prev_calib_;
  double last_change_deg_ = 0.0, rms_change_deg_ = 0.0;
  std::string reason_;
};

std::unique_ptr<ceres::LossFunction> makeLoss(const std::string& name, double scale) {
  if (name == "huber") return std::make_unique<ceres::HuberLoss>(scale);
  if (name == "cauchy") return std::make_unique<ceres::CauchyLoss>(scale);
  if (name == "none") return nullptr;
  throw InputError::badSetting(Setting::Loss, "unknown loss '" + name + "' (use huber, cauchy or none)");
}

double seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

}  // namespace

double robustLinkSigma(const LinkInputs& in, const std::vector<Quat>& q1,
                       const std::vector<Quat>& q2) {
  std::vector<double> comps;
  comps.reserve(3 * in.size());
  for (std::size_t k = 0; k < in.size(); ++k) {
    const auto c = static_cast<Eigen::Index>(k);
    const Vec3 e = q1[k] * Vec3(in.a1.col(c)) - q2[k] * Vec3(in.a2.col(c));
    for (int a = 0; a < 3; ++a) comps.push_back(std::abs(e[a]));
  }
  return 1.4826 * median(std::move(comps));
}

namespace {

/// Opt.-algorithm 2 as one Ceres problem, and everything it points into:
/// the quaternions (sample t: q_GS1 at 8t, q_GS2 at 8t + 4), the gyro-bias
/// segments, the calibration block and the cost functions (in deques: stable
/// addresses, few allocations; the problem does not own them).
struct SmootherProblem {
  const LinkInputs& in;
  const SmootherOptions& opt;
  std::size_t n;
  std::vector<double> x;
  // Gyro-bias corrections: segment j covers samples [j L, (j+1) L);
  // segment j: sensor 1 at 6j, sensor 2 at 6j+3.
  bool with_bias;
  std::size_t seg_len, n_seg;
  std::vector<double> bias;
  // The calibration block c = [r1; r2; b1; b2] (unless all of it is held).
  bool calibrate;
  Eigen::Matrix<double, 12, 1> calib;
  std::optional<ceres::SubsetManifold> held;
  std::optional<CalibrationPriorCost> calib_prior;
  std::deque<LinkCost> links;
  std::deque<CalibratedLinkCost> calib_links;
  std::deque<DynamicsCost> dyn;
  std::deque<RandomWalkStep> bias_steps;
  std::deque<ZeroMeanPrior> bias_priors;
  OrientationPriorCost prior;
  ceres::QuaternionManifold manifold;
  std::unique_ptr<ceres::LossFunction> loss;
  ceres::Problem problem;

  static ceres::Problem::Options problemOptions() {
    ceres::Problem::Options po;
    po.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    po.disable_all_safety_checks = true;
    return po;
  }

  SmootherProblem(const LinkInputs& inputs, const std::vector<Quat>& q1_0,
                  const std::vector<Quat>& q2_0, const SmootherOptions& options)
      : in(inputs),
        opt(options),
        n(inputs.size()),
        x(8 * n),
        with_bias(options.bias_segment_s > 0.0),
        seg_len(with_bias ? std::max<std::size_t>(
                                1, static_cast<std::size_t>(options.bias_segment_s / inputs.dt))
                          : n),
        n_seg(with_bias ? (n + seg_len - 1) / seg_len : 1),
        bias(6 * n_seg, 0.0),
        calibrate(options.calibrate && !(options.fix_r && options.fix_bias) && !inputs.K1.empty()),
        calib(inputs.calibration.stacked()),
        prior(q1_0.front().normalized(), 1.0 / options.init_sigma),
        loss(makeLoss(options.loss, options.loss_scale)),
        problem(problemOptions()) {
    for (std::size_t k = 0; k < n; ++k) {
      quatToWxyz(q1_0[k].normalized(), &x[8 * k]);
      quatToWxyz(q2_0[k].normalized(), &x[8 * k + 4]);
    }
  }

  double* q1p(std::size_t k) { return &x[8 * k]; }
  double* q2p(std::size_t k) { return &x[8 * k + 4]; }
  double* bp(int sensor, std::size_t k) { return &bias[6 * (k / seg_len) + 3 * sensor]; }

  /// The orientations on their manifold and the gyro-bias segments: a
  /// zero-mean prior on the first, a random walk between neighbours (or held
  /// at zero without segments).
  void addStateBlocks() {
    for (std::size_t k = 0; k < n; ++k) {
      problem.AddParameterBlock(q1p(k), 4, &manifold);
      problem.AddParameterBlock(q2p(k), 4, &manifold);
    }
    for (std::size_t j = 0; j < n_seg; ++j) {
      problem.AddParameterBlock(&bias[6 * j], 3);
      problem.AddParameterBlock(&bias[6 * j + 3], 3);
    }
    if (with_bias) {
      bias_priors.emplace_back(opt.bias_prior_sigma);
      problem.AddResidualBlock(&bias_priors.back(), nullptr, &bias[0]);
      problem.AddResidualBlock(&bias_priors.back(), nullptr, &bias[3]);
      bias_steps.emplace_back(opt.bias_random_walk *
                              std::sqrt(static_cast<double>(seg_len) * in.dt));
      for (std::size_t j = 1; j < n_seg; ++j) {
        problem.AddResidualBlock(&bias_steps.back(), nullptr, &bias[6 * (j - 1)], &bias[6 * j]);
        problem.AddResidualBlock(&bias_steps.back(), nullptr, &bias[6 * (j - 1) + 3],
                                 &bias[6 * j + 3]);
      }
    } else {
      problem.SetParameterBlockConstant(&bias[0]);
      problem.SetParameterBlockConstant(&bias[3]);
    }
    problem.AddResidualBlock(&prior, nullptr, q1p(0));
  }

  /// The calibration block with its prior: zero-mean r (weak) and biases; a
  /// hinge's unobservable direction of (r1, r2) held at its start value.
  void addCalibrationBlock() {
    if (!calibrate) return;
    if (opt.fix_r || opt.fix_bias) {
      std::vector<int> constant;
      for (int i = 0; i < 6; ++i) constant.push_back(opt.fix_r ? i : i + 6);
      held.emplace(12, constant);
      problem.AddParameterBlock(calib.data(), 12, &*held);
    } else {
      problem.AddParameterBlock(calib.data(), 12);
    }
    Eigen::Matrix<double, 12, 12> info = Eigen::Matrix<double, 12, 12>::Zero();
    info.diagonal().head<6>().setConstant(1.0 / (opt.r_prior_sigma * opt.r_prior_sigma));
    info.diagonal().tail<6>().setConstant(1.0 /
                                          (opt.acc_bias_prior_sigma * opt.acc_bias_prior_sigma));
    Eigen::Matrix<double, 12, 1> c0 = Eigen::Matrix<double, 12, 1>::Zero();
    if (opt.hinge_direction && !opt.fix_r) {
      const Eigen::Matrix<double, 6, 1> v = opt.hinge_direction->normalized();
      info.topLeftCorner<6, 6>() += v * v.transpose() / (opt.hinge_sigma * opt.hinge_sigma);
      // The prior's mean: zero across the axis, the start along it.
      c0.head<6>() = v * v.dot(calib.head<6>());
    }
    const Eigen::Matrix<double, 12, 12> L = info.llt().matrixU();
    calib_prior.emplace(c0, L);
    problem.AddResidualBlock(&*calib_prior, nullptr, calib.data());
  }

  /// Per sample: the link (paper eq. 4-5; robust loss) and the gyro dynamics
  /// of both sensors between neighbours.
  void addSampleResiduals(double link_sigma, double gyr_sigma1, double gyr_sigma2) {
    const double s_link = 1.0 / link_sigma;
    const double s_w1 = 1.0 / (gyr_sigma1 * in.dt), s_w2 = 1.0 / (gyr_sigma2 * in.dt);
    for (std::size_t k = 0; k < n; ++k) {
      const auto c = static_cast<Eigen::Index>(k);
      if (calibrate) {
        calib_links.emplace_back(in.y1.col(c), in.K1[k], in.y2.col(c), in.K2[k], s_link);
        problem.AddResidualBlock(&calib_links.back(), loss.get(), q1p(k), q2p(k), calib.data());
      } else {
        links.emplace_back(in.a1.col(c), in.a2.col(c), s_link);
        problem.AddResidualBlock(&links.back(), loss.get(), q1p(k), q2p(k));
      }
      if (k > 0) {
        dyn.emplace_back(in.phi1[k], in.dt, s_w1);
        problem.AddResidualBlock(&dyn.back(), nullptr, q1p(k - 1), q1p(k), bp(0, k));
        dyn.emplace_back(in.phi2[k], in.dt, s_w2);
        problem.AddResidualBlock(&dyn.back(), nullptr, q2p(k - 1), q2p(k), bp(1, k));
      }
    }
  }

  ceres::Solver::Options solverOptions() {
    ceres::Solver::Options so;
    so.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
    so.sparse_linear_algebra_library_type = opt.sparse_library == "eigen" ? ceres::EIGEN_SPARSE
                                            : opt.sparse_library == "cxsparse"
                                                ? ceres::CX_SPARSE
                                                : ceres::SUITE_SPARSE;
    if (opt.banded_ordering) {
      auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
      for (std::size_t k = 0; k < n; ++k) {
        ordering->AddElementToGroup(q1p(k), static_cast<int>(k));
        ordering->AddElementToGroup(q2p(k), static_cast<int>(k));
      }
      // A segment's bias blocks right after the segment's last sample.
      for (std::size_t j = 0; j < n_seg; ++j) {
        const int g = static_cast<int>(std::min(n - 1, (j + 1) * seg_len - 1));
        ordering->AddElementToGroup(&bias[6 * j], g);
        ordering->AddElementToGroup(&bias[6 * j + 3], g);
      }
      // The calibration touches every sample: last, so the factor stays
      // banded with one dense border.
      if (calibrate) ordering->AddElementToGroup(calib.data(), static_cast<int>(n));
      so.linear_solver_ordering = ordering;
    }
    so.num_threads =
        opt.threads > 0 ? opt.threads : std::max(1u, std::thread::hardware_concurrency());
    so.max_num_iterations = opt.max_iterations;
    // Start as Gauss-Newton (the paper's Opt.-algorithm 2): from the filter's
    // estimate the full step is good; LM's damping only returns if a step fails.
    so.initial_trust_region_radius = opt.initial_trust_radius;
    so.function_tolerance = opt.function_tolerance;
    so.gradient_tolerance = 1e-12;
    so.parameter_tolerance = 1e-10;
    so.logging_type = ceres::SILENT;
    so.update_state_every_iteration = true;  // the monitor reads the state
    return so;
  }

  /// Gauss-Newton covariance of the calibration block at the solution
  /// (robustified, whitened Jacobian; the held coordinates of a
  /// SubsetManifold get zero rows). Empty when Ceres cannot compute it.
  Eigen::MatrixXd calibrationCovariance(int threads) {
    const auto tc = std::chrono::steady_clock::now();
    ceres::Covariance::Options co;
    co.num_threads = threads;
    co.algorithm_type = ceres::SPARSE_QR;
    ceres::Covariance cov(co);
    const std::vector<std::pair<const double*, const double*>> blocks = {
        {calib.data(), calib.data()}};
    Eigen::MatrixXd out;
    if (cov.Compute(blocks, &problem)) {
      Eigen::Matrix<double, 12, 12, Eigen::RowMajor> C;
      cov.GetCovarianceBlock(calib.data(), calib.data(), C.data());
      out = C;
    } else {
      logger().warn("smoother{}: the calibration's covariance could not be computed",
                    opt.log_label);
    }
    logger().info("smoother{}: calibration covariance in {:.3f} s", opt.log_label, seconds(tc));
    return out;
  }

  /// The solution into `res`: orientations, bias corrections, calibration,
  /// and the count of link residuals beyond the loss scale.
  void extract(SmootherResult& res) {
    res.calibration = in.calibration;
    if (calibrate) {
      res.calibration = LinkCalibration::fromStacked(calib.data());
      res.calibrated = true;
    }
    if (with_bias) {
      for (std::size_t j = 0; j < n_seg; ++j) {
        res.bias_correction1.emplace_back(bias[6 * j], bias[6 * j + 1], bias[6 * j + 2]);
        res.bias_correction2.emplace_back(bias[6 * j + 3], bias[6 * j + 4], bias[6 * j + 5]);
      }
    }
    res.q_GS1.resize(n);
    res.q_GS2.resize(n);
    const double thr = opt.loss_scale * res.link_sigma;
    const LinkCalibration& cal = res.calibration;
    for (std::size_t k = 0; k < n; ++k) {
      res.q_GS1[k] = quatFromWxyz(q1p(k)).normalized();
      res.q_GS2[k] = quatFromWxyz(q2p(k)).normalized();
      const auto c = static_cast<Eigen::Index>(k);
      const Vec3 a1 = calibrate ? Vec3(in.y1.col(c) - cal.b1 + in.K1[k] * cal.r1) : in.a1.col(c);
      const Vec3 a2 = calibrate ? Vec3(in.y2.col(c) - cal.b2 + in.K2[k] * cal.r2) : in.a2.col(c);
      const Vec3 e = res.q_GS1[k] * a1 - res.q_GS2[k] * a2;
      if (e.norm() > thr) ++res.outliers;
    }
  }
};

/// The solver's summary into `res`, and the decision "converged": Ceres
/// converged, the monitor stopped on the angle change, or the iteration
/// limit came while the last iteration moved no angle by what matters.
/// Throws EstimationError otherwise.
void judgeSolve(const ceres::Solver::Summary& summary, const ProgressMonitor& progress,
                const SmootherOptions& opt, SmootherResult& res) {
  res.time_solve_s = summary.total_time_in_seconds;
  res.time_linear_solver_s = summary.linear_solver_time_in_seconds;
  res.time_jacobian_s = summary.jacobian_evaluation_time_in_seconds;
  res.time_preprocessor_s = summary.preprocessor_time_in_seconds;
  res.iterations = static_cast<int>(summary.iterations.size()) - 1;
  res.initial_cost = summary.initial_cost;
  res.final_cost = summary.final_cost;
  res.termination = ceres::TerminationTypeToString(summary.termination_type);
  res.message = summary.message;
  res.converged = summary.termination_type == ceres::CONVERGENCE ||
                  summary.termination_type == ceres::USER_SUCCESS;
  res.last_angle_change_deg = progress.lastChangeDeg();
  if (summary.termination_type == ceres::USER_SUCCESS) res.message = progress.reason();
  if (!res.converged && summary.termination_type == ceres::NO_CONVERGENCE &&
      res.last_angle_change_deg < opt.accept_angle_change_deg) {
    // The cost still creeps, but the angles no longer move by what matters.
    res.message = "stopped after " + std::to_string(res.iterations) +
                  " iterations; the last changed no angle by more than " +
                  shortNumber(res.last_angle_change_deg) + " deg";
    logger().warn("smoother{}: {}", opt.log_label, res.message);
    res.converged = true;
  }
  logger().debug("{}", summary.BriefReport());
  logger().info("smoother{}: {} after {} iterations, cost {:.6e} -> {:.6e}, {:.3f} s",
                opt.log_label, res.termination, res.iterations, res.initial_cost, res.final_cost,
                res.time_setup_s + res.time_solve_s);
  if (!summary.IsSolutionUsable() || !std::isfinite(summary.final_cost)) {
    throw EstimationError("the smoother failed: " + summary.message);
  }
  if (!res.converged) {
    throw EstimationError("the smoother did not converge in " + std::to_string(res.iterations) +
                              " iterations (" + summary.message +
                              "); allow more iterations (max_iterations), or check the input",
                          Setting::MaxIterations);
  }
}

}  // namespace

SmootherResult runSmoother(const LinkInputs& in, double gyr_noise1, double gyr_noise2,
                           const std::vector<Quat>& q1_0, const std::vector<Quat>& q2_0,
                           const SmootherOptions& opt) {
  const auto t0 = std::chrono::steady_clock::now();
  SmootherResult res;
  res.link_sigma = opt.link_sigma > 0.0 ? opt.link_sigma : robustLinkSigma(in, q1_0, q2_0);
  // A floor keeps a noise-free (simulated) trial well conditioned.
  res.link_sigma = std::max(res.link_sigma, 1e-3);
  res.gyr_sigma1 = std::max(gyr_noise1, 1e-5);
  res.gyr_sigma2 = std::max(gyr_noise2, 1e-5);
  logger().info("smoother: {} samples, link sigma {:.4f} m/s^2, gyro sigma {:.4g}/{:.4g} rad/s",
                in.size(), res.link_sigma, res.gyr_sigma1, res.gyr_sigma2);

  SmootherProblem p(in, q1_0, q2_0, opt);
  p.addStateBlocks();
  p.addCalibrationBlock();
  p.addSampleResiduals(res.link_sigma, res.gyr_sigma1, res.gyr_sigma2);
  ceres::Solver::Options so = p.solverOptions();
  ProgressMonitor progress(p.x, p.calibrate ? p.calib.data() : nullptr, opt.min_cost_decrease,
                           opt.max_angle_change_deg, opt.log_label);
  so.callbacks.push_back(&progress);
  res.time_setup_s = seconds(t0);

  ceres::Solver::Summary summary;
  ceres::Solve(so, &p.problem, &summary);
  judgeSolve(summary, progress, opt, res);
  if (p.calibrate && opt.covariance) res.calibration_covariance = p.calibrationCovariance(so.num_threads);
  p.extract(res);
  return res;
}

void combineCalibrations(const std::vector<LinkCalibration>& cals,
                         const std::vector<Eigen::MatrixXd>& covs, LinkCalibration* out,
                         Eigen::MatrixXd* out_cov) {
  using Mat12d = Eigen::Matrix<double, 12, 12>;
  using Vec12d = Eigen::Matrix<double, 12, 1>;
  const bool weighted = std::all_of(covs.begin(), covs.end(), [](const Eigen::MatrixXd& c) {
    return c.rows() == 12 && c.cols() == 12 && c.allFinite();
  });
  Vec12d mean = Vec12d::Zero();
  if (!weighted) {
    for (const auto& c : cals) mean += c.stacked() / static_cast<double>(cals.size());
    *out = LinkCalibration::fromStacked(mean.data());
    out_cov->resize(0, 0);
    return;
  }
  // Information-weighted mean: sum L_i c_i / sum L_i with L_i the
  // (pseudo-)inverse of window i's covariance (held parts have no
  // information). Overlapping margins count twice: slightly optimistic.
  auto pinv = [](const Mat12d& C) {
    const Eigen::SelfAdjointEigenSolver<Mat12d> eig(C);
    const double top = eig.eigenvalues().maxCoeff();
    Vec12d inv = Vec12d::Zero();
    for (int i = 0; i < 12; ++i) {
      if (eig.eigenvalues()[i] > 1e-12 * top) inv[i] = 1.0 / eig.eigenvalues()[i];
    }
    return Mat12d(eig.eigenvectors() * inv.asDiagonal() * eig.eigenvectors().transpose());
  };
  Mat12d info = Mat12d::Zero();
  Vec12d weighted_sum = Vec12d::Zero();
  for (std::size_t i = 0; i < cals.size(); ++i) {
    const Mat12d L = pinv(covs[i]);
    info += L;
    weighted_sum += L * cals[i].stacked();
  }
  const Mat12d C = pinv(info);
  mean = C * weighted_sum;
  // Held parts (no information anywhere): the plain mean.
  for (int i = 0; i < 12; ++i) {
    if (info(i, i) <= 0.0) {
      mean[i] = 0.0;
      for (const auto& c : cals) mean[i] += c.stacked()[i] / static_cast<double>(cals.size());
    }
  }
  *out = LinkCalibration::fromStacked(mean.data());
  *out_cov = C;
}

LinkInputs sliceLinkInputs(const LinkInputs& in, std::size_t begin, std::size_t end) {
  LinkInputs out;
  out.dt = in.dt;
  const auto b = static_cast<Eigen::Index>(begin), m = static_cast<Eigen::Index>(end - begin);
  out.a1 = in.a1.middleCols(b, m);
  out.a2 = in.a2.middleCols(b, m);
  out.y1 = in.y1.middleCols(b, m);
  out.y2 = in.y2.middleCols(b, m);
  out.calibration = in.calibration;
  auto cut = [&](const auto& v) {
    return std::decay_t<decltype(v)>(v.begin() + b, v.begin() + b + m);
  };
  out.phi1 = cut(in.phi1);
  out.phi2 = cut(in.phi2);
  out.dq1 = cut(in.dq1);
  out.dq2 = cut(in.dq2);
  if (!in.K1.empty()) {
    out.K1 = cut(in.K1);
    out.K2 = cut(in.K2);
  }
  // The first sample of a slice has no step into it.
  out.phi1[0] = out.phi2[0] = Vec3::Zero();
  out.dq1[0] = out.dq2[0] = Quat::Identity();
  return out;
}

LinkInputs decimateLinkInputs(const LinkInputs& in, std::size_t m) {
  LinkInputs out;
  const std::size_t n = in.size();
  const std::size_t nd = m > 0 ? (n + m - 1) / m : 0;
  out.dt = in.dt * static_cast<double>(m);
  out.calibration = in.calibration;
  out.a1.resize(3, static_cast<Eigen::Index>(nd));
  out.a2.resize(3, static_cast<Eigen::Index>(nd));
  out.y1.resize(3, static_cast<Eigen::Index>(nd));
  out.y2.resize(3, static_cast<Eigen::Index>(nd));
  out.K1.resize(nd);
  out.K2.resize(nd);
  out.phi1.assign(nd, Vec3::Zero());
  out.phi2.assign(nd, Vec3::Zero());
  out.dq1.assign(nd, Quat::Identity());
  out.dq2.assign(nd, Quat::Identity());
  for (std::size_t j = 0; j < nd; ++j) {
    const std::size_t k = j * m;
    const auto c = static_cast<Eigen::Index>(k), cj = static_cast<Eigen::Index>(j);
    out.a1.col(cj) = in.a1.col(c);
    out.a2.col(cj) = in.a2.col(c);
    out.y1.col(cj) = in.y1.col(c);
    out.y2.col(cj) = in.y2.col(c);
    out.K1[j] = in.K1[k];
    out.K2[j] = in.K2[k];
    if (j > 0) {
      // The m steps (k - m, k] composed: q_k = q_{k-m} dq_{k-m+1} ... dq_k.
      Quat d1 = Quat::Identity(), d2 = Quat::Identity();
      for (std::size_t i = k - m + 1; i <= k; ++i) {
        d1 = d1 * in.dq1[i];
        d2 = d2 * in.dq2[i];
      }
      out.dq1[j] = d1.normalized();
      out.dq2[j] = d2.normalized();
      out.phi1[j] = quatLog(out.dq1[j]);
      out.phi2[j] = quatLog(out.dq2[j]);
    }
  }
  return out;
}

namespace {

/// Full rate from a solution at every m-th sample: between two reduced
/// samples, the orientation carried forward from the earlier one and
/// backward from the later one along the gyro steps, blended in proportion
/// to the distance (slerp), so the two meet without a jump.
void interpolateAlongGyro(const LinkInputs& in, std::size_t m, const std::vector<Quat>& r1,
                          const std::vector<Quat>& r2, std::vector<Quat>* o1,
                          std::vector<Quat>* o2) {
  const std::size_t n = in.size();
  std::vector<Quat>& s1 = *o1;
  std::vector<Quat>& s2 = *o2;
  s1.assign(n, Quat::Identity());
  s2.assign(n, Quat::Identity());
  const std::size_t nd = r1.size();
  for (std::size_t j = 0; j < nd; ++j) {
    const std::size_t k0 = j * m, k1 = std::min(n - 1, (j + 1) * m);
    s1[k0] = r1[j];
    s2[k0] = r2[j];
    if (j + 1 >= nd) {  // the tail after the last reduced sample: carried forward
      for (std::size_t k = k0 + 1; k < n; ++k) {
        s1[k] = (s1[k - 1] * in.dq1[k]).normalized();
        s2[k] = (s2[k - 1] * in.dq2[k]).normalized();
      }
      break;
    }
    Quat f1 = s1[k0], f2 = s2[k0];
    std::vector<Quat> b1(k1 - k0 + 1), b2(k1 - k0 + 1);
    b1.back() = r1[j + 1];
    b2.back() = r2[j + 1];
    for (std::size_t k = k1; k > k0 + 1; --k) {
      b1[k - 1 - k0] = (b1[k - k0] * in.dq1[k].conjugate()).normalized();
      b2[k - 1 - k0] = (b2[k - k0] * in.dq2[k].conjugate()).normalized();
    }
    for (std::size_t k = k0 + 1; k < k1; ++k) {
      f1 = (f1 * in.dq1[k]).normalized();
      f2 = (f2 * in.dq2[k]).normalized();
      const double w = static_cast<double>(k - k0) / static_cast<double>(k1 - k0);
      s1[k] = f1.slerp(w, b1[k - k0]).normalized();
      s2[k] = f2.slerp(w, b2[k - k0]).normalized();
    }
  }
}

/// The smoother on every m-th sample of `in` (the gyro steps between composed:
/// their noise adds up, sigma sqrt(m) per composed step), its solution then
/// interpolated along the gyro to every sample. `ro` is solved as it is.
SmootherResult solveReduced(const LinkInputs& in, double gyr_noise1, double gyr_noise2,
                            const std::vector<Quat>& q1_0, const std::vector<Quat>& q2_0,
                            SmootherOptions ro, std::size_t m, const std::string& what) {
  const LinkInputs dec = decimateLinkInputs(in, m);
  std::vector<Quat> a(dec.size()), b(dec.size());
  for (std::size_t j = 0; j < dec.size(); ++j) {
    a[j] = q1_0[j * m];
    b[j] = q2_0[j * m];
  }
  ro.log_label += " [" + what + " " + shortNumber(1.0 / dec.dt) + " Hz]";
  const double sm = std::sqrt(static_cast<double>(m));
  SmootherResult red = runSmootherWindowed(dec, gyr_noise1 * sm, gyr_noise2 * sm, a, b, ro);
  std::vector<Quat> s1, s2;
  interpolateAlongGyro(in, m, red.q_GS1, red.q_GS2, &s1, &s2);
  red.q_GS1 = std::move(s1);
  red.q_GS2 = std::move(s2);
  return red;
}

/// High rates: the smoother at every m-th sample (the gyro steps between
/// composed, m = the smallest that brings the rate to max_rate_hz at most),
/// then interpolated along the gyro. At 1 kHz the link's samples are a
/// tenfold oversampling of what body motion holds, and a full-rate problem
/// costs ten times the time and memory.
SmootherResult smoothDecimated(const LinkInputs& in, double gyr_noise1, double gyr_noise2,
                               const std::vector<Quat>& q1_0, const std::vector<Quat>& q2_0,
                               const SmootherOptions& opt, std::size_t m) {
  SmootherOptions ro = opt;
  ro.max_rate_hz = 0.0;
  SmootherResult red = solveReduced(in, gyr_noise1, gyr_noise2, q1_0, q2_0, ro, m, "at");
  red.solved_rate_hz = 1.0 / (in.dt * static_cast<double>(m));
  return red;
}

/// The calibration from a smoother at a reduced rate: every m-th sample's
/// link, the gyro steps between composed (their noise adds up: sigma sqrt(m)
/// per composed step). Then the full-rate smoother with the calibration held,
/// started from the reduced solution carried along the gyro steps.
/// The calibration's border in the normal equations (12 columns touching
/// every sample) makes each factorisation several times dearer; at 25 Hz
/// the constants r and b are still determined by thousands of samples.
SmootherResult calibrateReduced(const LinkInputs& in, double gyr_noise1, double gyr_noise2,
                                const std::vector<Quat>& q1_0, const std::vector<Quat>& q2_0,
                                const SmootherOptions& opt, std::size_t m) {
  SmootherOptions ro = opt;
  ro.calibration_rate_hz = 0.0;  // solve this one as it is
  SmootherResult red = solveReduced(in, gyr_noise1, gyr_noise2, q1_0, q2_0, ro, m, "calibration at");
  red.calibration_iterations = red.iterations;
  red.calibration_rate_hz = 1.0 / (in.dt * static_cast<double>(m));
  if (!opt.refine_full_rate) return red;
  LinkInputs full = in;
  full.recalibrate(red.calibration);
  SmootherOptions fo = opt;
  fo.calibrate = false;
  SmootherResult res = runSmootherWindowed(full, gyr_noise1, gyr_noise2, red.q_GS1, red.q_GS2, fo);
  res.calibration = red.calibration;
  res.calibration_covariance = red.calibration_covariance;
  res.calibrated = true;
  res.calibration_iterations = red.iterations;
  res.calibration_rate_hz = red.calibration_rate_hz;
  return res;
}

}  // namespace

SmootherResult runSmootherWindowed(const LinkInputs& in, double gyr_noise1, double gyr_noise2,
                                   const std::vector<Quat>& q1_0, const std::vector<Quat>& q2_0,
                                   const SmootherOptions& opt) {
  const std::size_t n = in.size();
  if (opt.max_rate_hz > 0.0 && 1.0 / in.dt > opt.max_rate_hz * (1.0 + 1e-9)) {
    const auto m = static_cast<std::size_t>(std::ceil(1.0 / (in.dt * opt.max_rate_hz) - 1e-9));
    if (m >= 2) return smoothDecimated(in, gyr_noise1, gyr_noise2, q1_0, q2_0, opt, m);
  }
  if (opt.calibrate && !(opt.fix_r && opt.fix_bias) && opt.calibration_rate_hz > 0.0 &&
      !in.K1.empty()) {
    const auto m = static_cast<std::size_t>(std::floor(1.0 / (in.dt * opt.calibration_rate_hz)));
    if (m >= 2) return calibrateReduced(in, gyr_noise1, gyr_noise2, q1_0, q2_0, opt, m);
  }
  const unsigned cores = std::max(1u, std::thread::hardware_concurrency());
  const unsigned workers_max = opt.threads > 0 ? static_cast<unsigned>(opt.threads) : cores;
  const auto margin = static_cast<std::size_t>(opt.margin_s / in.dt);
  // Cores of at most window_s; on several cores, trials with at least
  // min_parallel_core_s per core are split so that every core solves one.
  std::size_t n_win = 1;
  if (opt.window_s > 0.0) {
    const auto core_max = static_cast<std::size_t>(opt.window_s / in.dt);
    if (n > core_max + 2 * margin) n_win = (n + core_max - 1) / core_max;
    const auto core_min = static_cast<std::size_t>(opt.min_parallel_core_s / in.dt);
    if (workers_max > 1 && core_min > 0) {
      n_win = std::max<std::size_t>(n_win, std::min<std::size_t>(workers_max, n / core_min));
    }
  }
  if (n_win <= 1) return runSmoother(in, gyr_noise1, gyr_noise2, q1_0, q2_0, opt);

  // One link sigma for the whole trial, from the starting point.
  SmootherOptions wopt = opt;
  if (wopt.link_sigma <= 0.0) wopt.link_sigma = std::max(robustLinkSigma(in, q1_0, q2_0), 1e-3);
  const unsigned workers = static_cast<unsigned>(std::min<std::size_t>(workers_max, n_win));
  wopt.threads = std::max(1u, workers_max / workers);
  struct Window {
    std::size_t c0, c1, w0, w1;
    SmootherResult r;
  };
  std::vector<Window> wins(n_win);
  for (std::size_t i = 0; i < n_win; ++i) {
    Window& w = wins[i];
    w.c0 = i * n / n_win;
    w.c1 = (i + 1) * n / n_win;
    w.w0 = w.c0 > margin ? w.c0 - margin : 0;
    w.w1 = std::min(n, w.c1 + margin);
  }
  logger().info("smoother: {} windows of ~{:.0f} s (+{:.0f} s margins), {} at a time", n_win,
               static_cast<double>(n) / static_cast<double>(n_win) * in.dt, opt.margin_s, workers);
  parallelFor(n_win, workers, [&](std::size_t i) {
    Window& w = wins[i];
    SmootherOptions o = wopt;
    o.log_label = " [window " + std::to_string(i + 1) + "/" + std::to_string(n_win) + "]";
    const std::vector<Quat> a(q1_0.begin() + static_cast<long>(w.w0),
                              q1_0.begin() + static_cast<long>(w.w1));
    const std::vector<Quat> b(q2_0.begin() + static_cast<long>(w.w0),
                              q2_0.begin() + static_cast<long>(w.w1));
    w.r = runSmoother(sliceLinkInputs(in, w.w0, w.w1), gyr_noise1, gyr_noise2, a, b, o);
  });

  SmootherResult total;
  total.q_GS1.resize(n);
  total.q_GS2.resize(n);
  total.windows = static_cast<int>(n_win);
  total.converged = true;
  for (std::size_t i = 0; i < n_win; ++i) {
    const Window& w = wins[i];
    // Match this window's global frame to the previous one at the join.
    Quat C = Quat::Identity();
    if (i > 0) C = total.q_GS1[w.c0 - 1] * w.r.q_GS1[w.c0 - 1 - w.w0].conjugate();
    for (std::size_t k = w.c0; k < w.c1; ++k) {
      total.q_GS1[k] = (C * w.r.q_GS1[k - w.w0]).normalized();
      total.q_GS2[k] = (C * w.r.q_GS2[k - w.w0]).normalized();
    }
    total.iterations += w.r.iterations;
    total.initial_cost += w.r.initial_cost;
    total.final_cost += w.r.final_cost;
    total.converged = total.converged && w.r.converged;
    total.termination = w.r.termination;
    total.message = w.r.message;
    total.link_sigma = w.r.link_sigma;
    total.gyr_sigma1 = w.r.gyr_sigma1;
    total.gyr_sigma2 = w.r.gyr_sigma2;
    total.outliers += w.r.outliers;
    total.time_setup_s += w.r.time_setup_s;
    total.time_solve_s += w.r.time_solve_s;
    total.time_linear_solver_s += w.r.time_linear_solver_s;
    total.time_jacobian_s += w.r.time_jacobian_s;
    total.time_preprocessor_s += w.r.time_preprocessor_s;
    total.bias_correction1.insert(total.bias_correction1.end(), w.r.bias_correction1.begin(),
                                  w.r.bias_correction1.end());
    total.bias_correction2.insert(total.bias_correction2.end(), w.r.bias_correction2.begin(),
                                  w.r.bias_correction2.end());
    total.last_angle_change_deg = std::max(total.last_angle_change_deg, w.r.last_angle_change_deg);
  }
  total.calibration = in.calibration;
  if (wins.front().r.calibrated) {
    std::vector<LinkCalibration> cals;
    std::vector<Eigen::MatrixXd> covs;
    for (const auto& w : wins) {
      cals.push_back(w.r.calibration);
      covs.push_back(w.r.calibration_covariance);
    }
    total.calibrated = true;
    combineCalibrations(cals, covs, &total.calibration, &total.calibration_covariance);
  }
  return total;
}

}  // namespace jointkin
