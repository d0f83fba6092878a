#include "jointkin/estimation/smoother.hpp"

#include <ceres/ceres.h>

#include <algorithm>
#include <chrono>
#include <optional>
#include <cmath>
#include <limits>
#include <deque>
#include <Eigen/Eigenvalues>
#include <thread>

#include "jointkin/error.hpp"
#include "jointkin/estimation/smoother_residuals.hpp"
#include "jointkin/io/text_file.hpp"
#include "jointkin/log.hpp"
#include "jointkin/math/stats.hpp"
#include "jointkin/parallel.hpp"
#include "jointkin/profile.hpp"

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
  /// x: the orientations (sample k, sensor i at 4 (N k + i)); calib: the
  /// calibration (6J r then 3B b) or null.
  ProgressMonitor(const std::vector<double>& x, const ChainInputs& in, const double* calib,
                  double min_decrease, double max_angle_deg, std::string label)
      : x_(x),
        joints_(in.joints),
        n_sensors_(in.sensors.size()),
        calib_(calib),
        calib_dim_(in.calibration.dim()),
        r_dim_(6 * in.joints.size()),
        min_decrease_(min_decrease),
        max_angle_deg_(max_angle_deg),
        label_(std::move(label)),
        prev_(relative()) {
    if (calib_) prev_calib_.assign(calib_, calib_ + calib_dim_);
  }
  ceres::CallbackReturnType operator()(const ceres::IterationSummary& s) override {
    if (interruptRequested()) {
      interrupted_ = true;
      return ceres::SOLVER_ABORT;
    }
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
        for (std::size_t i = 0; i < calib_dim_; ++i) {
          double& d = i < r_dim_ ? dr : db;
          d = std::max(d, std::abs(calib_[i] - prev_calib_[i]));
        }
        prev_calib_.assign(calib_, calib_ + calib_dim_);
      }
      last_change_deg_ = change / kRadPerDeg;
    }
    logger().info(
        "smoother{}: iteration {:2d}: cost {:.6e}, change {:+.3e}, step {:.2e}, angle change "
        "rms {:.4f} max {:.4f} deg{}, {:.3f} s",
        label_, s.iteration, s.cost, -s.cost_change, s.step_norm, rms_change_deg_,
        std::isfinite(last_change_deg_) ? last_change_deg_ : 0.0,
        calib_ ? fmt::format(", r {:.3f} mm, b {:.4f} m/s^2", 1e3 * dr, db) : std::string(),
        s.cumulative_time_in_seconds);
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
  bool interrupted() const { return interrupted_; }
  /// The largest angle change of the last successful step [deg]; infinite
  /// when no step succeeded.
  double lastChangeDeg() const { return last_change_deg_; }

 private:
  /// Every joint's relative orientation at every sample.
  std::vector<Quat> relative() const {
    const std::size_t n = x_.size() / (4 * n_sensors_);
    std::vector<Quat> out(n * joints_.size());
    for (std::size_t k = 0; k < n; ++k) {
      for (std::size_t j = 0; j < joints_.size(); ++j) {
        const double* base = &x_[4 * n_sensors_ * k];
        out[k * joints_.size() + j] = quatFromWxyz(base + 4 * joints_[j].parent).conjugate() *
                                      quatFromWxyz(base + 4 * joints_[j].child);
      }
    }
    return out;
  }
  const std::vector<double>& x_;
  const std::vector<ChainJoint>& joints_;
  const std::size_t n_sensors_;
  const double* calib_;
  const std::size_t calib_dim_, r_dim_;
  const double min_decrease_, max_angle_deg_;
  const std::string label_;
  std::vector<Quat> prev_;
  std::vector<double> prev_calib_;
  // Infinite until a step is taken: a solve whose every step was rejected
  // (a start far from any solution) has not stopped moving, it never moved.
  double last_change_deg_ = std::numeric_limits<double>::infinity(), rms_change_deg_ = 0.0;
  std::string reason_;
  bool interrupted_ = false;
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

void setCalibrationMode(SmootherOptions& o, const std::string& mode) {
  if (mode != "none" && mode != "r" && mode != "b" && mode != "rb") {
    throw InputError("calibrate", 0, 0,
                     "unknown calibration '" + mode + "' (use none, r, b or rb)");
  }
  o.calibrate = mode != "none";
  o.fix_r = mode == "b";
  o.fix_bias = mode == "r";
}

WeakBiasAnalysis weakBiasDirections(const ChainInputs& in, std::size_t j,
                                    const std::vector<std::vector<Quat>>& q,
                                    const std::vector<double>& weight, double info_scale,
                                    double max_sigma) {
  // Unknowns x = [b_p; b_c; delta]: the two biases (sensor frames) and a
  // constant rotation delta of the child's orientation in its own frame,
  // R_GSc exp([delta x]). With e = R_p a_p - R_c a_c (eq. 4):
  //   de/db_p = -R_p,  de/db_c = R_c,  de/ddelta = R_c [a_c x].
  // delta is what the smoother can trade a bias against almost for free
  // when the child turns about one axis (a constant flexion offset costs the
  // gyro dynamics nothing about that axis), so it is marginalised (Schur
  // complement) before the biases' directions are judged.
  const ChainJoint& jt = in.joints[j];
  Eigen::Matrix<double, 9, 9> H = Eigen::Matrix<double, 9, 9>::Zero();
  Eigen::Matrix<double, 3, 9> A;
  for (std::size_t k = 0; k < in.size(); ++k) {
    const auto c = static_cast<Eigen::Index>(k);
    const Mat3 Rp = q[jt.parent][k].toRotationMatrix(), Rc = q[jt.child][k].toRotationMatrix();
    A << -Rp, Rc, Rc * skew(Vec3(jt.a_child.col(c)));
    H.noalias() += (weight[k] * weight[k]) * (A.transpose() * A);
  }
  H *= info_scale;
  // The offset that absorbs a bias error e: delta = -H_dd^-1 H_db e (the
  // least-squares delta at fixed biases); with it the Schur complement.
  const Eigen::Matrix<double, 3, 6> absorb =
      -H.bottomRightCorner<3, 3>().ldlt().solve(H.bottomLeftCorner<3, 6>());
  const Mat6 S = H.topLeftCorner<6, 6>() + H.topRightCorner<6, 3>() * absorb;
  Eigen::SelfAdjointEigenSolver<Mat6> es(S);
  WeakBiasAnalysis w;
  // Eigen sorts ascending: reversed, the weakest direction is the last column.
  for (int i = 0; i < 6; ++i) {
    w.directions.col(i) = es.eigenvectors().col(5 - i);
    const double lam = es.eigenvalues()(5 - i);
    w.sigma(i) = lam > 0.0 ? 1.0 / std::sqrt(lam) : std::numeric_limits<double>::infinity();
    w.offset_deg(i) = (absorb * (0.1 * w.directions.col(i))).norm() / kRadPerDeg;
    if (w.sigma(i) > max_sigma) ++w.held;
  }
  return w;
}

std::vector<std::string> weakBiasWarnings(const std::vector<WeakBiasAnalysis>& weak,
                                          const std::vector<std::string>& joint_names) {
  std::vector<std::string> out;
  for (std::size_t j = 0; j < weak.size(); ++j) {
    const WeakBiasAnalysis& w = weak[j];
    if (w.held == 0) continue;
    const double sigma = w.sigma(5 - w.held + 1);  // the best determined of the held
    const double offset = w.offset_deg.tail(w.held).maxCoeff();
    const char* them = w.held == 1 ? "it" : "them";
    out.push_back(fmt::format(
        "{}the motion leaves {} combination{} of the two accelerometer biases undetermined (the "
        "link's 1-sigma over a minute of it: {:.2g} m/s^2 or more), held at the joint-centre "
        "fit's; a bias error of 0.1 m/s^2 along {} would offset the joint angles by up to "
        "{:.2f} deg (segments that turn or take varied orientations determine {}, or give the "
        "biases from a calibration)",
        j < joint_names.size() ? joint_names[j] + ": " : "", w.held, w.held == 1 ? "" : "s",
        sigma, them, offset, them));
  }
  return out;
}

double robustLinkSigma(const ChainInputs& in, std::size_t j,
                       const std::vector<std::vector<Quat>>& q) {
  const ChainJoint& jt = in.joints[j];
  const std::vector<Quat>&qp = q[jt.parent], &qc = q[jt.child];
  std::vector<double> comps;
  comps.reserve(3 * in.size());
  for (std::size_t k = 0; k < in.size(); ++k) {
    const auto c = static_cast<Eigen::Index>(k);
    const Vec3 e = qp[k] * Vec3(jt.a_parent.col(c)) - qc[k] * Vec3(jt.a_child.col(c));
    for (int a = 0; a < 3; ++a) comps.push_back(std::abs(e[a]));
  }
  return 1.4826 * median(std::move(comps));
}

namespace {

/// The sparse Cholesky for one solve. "auto": Eigen's simplicial
/// factorisation for a calibration solve of four or more sensors (per sample
/// a block of 12+ unknowns and a dense border of 6 per joint and 3 per bias
/// correction), SuiteSparse's supernodal one otherwise. Measured on this
/// machine (2026-12-22, docs/performance.md): the 4-sensor 7-min chain's
/// 25-Hz calibration solve took 0.37 s per iteration with SuiteSparse and
/// about 0.23 s with Eigen (end to end 3.6-3.8 s -> 2.5 s, the angles the
/// same to 1e-7 deg); with 3 sensors the two were even (1.38-1.69 s), with
/// 2 sensors SuiteSparse was faster (7-min chair rises 1.8 s against 2.0 s),
/// and the solves without the border were faster with SuiteSparse for every N.
ceres::SparseLinearAlgebraLibraryType sparseLibrary(const std::string& name, bool calibration,
                                                   std::size_t sensors) {
  if (name == "eigen") return ceres::EIGEN_SPARSE;
  if (name == "cxsparse") return ceres::CX_SPARSE;
  if (name == "auto" && calibration && sensors >= 4) return ceres::EIGEN_SPARSE;
  return ceres::SUITE_SPARSE;
}

/// Opt.-algorithm 2 as one Ceres problem, and everything it points into:
/// the quaternions (sample k, sensor i at 4 (N k + i)), the gyro-bias
/// segments, the calibration blocks and the cost functions (in deques:
/// stable addresses, few allocations; the problem does not own them).
struct SmootherProblem {
  const ChainInputs& in;
  const SmootherOptions& opt;
  std::size_t n, N, J;
  std::size_t B;  ///< accelerometer-bias blocks (ChainJoint::bias_parent/bias_child)
  std::vector<double> x;
  // Gyro-bias corrections: segment s covers samples [s L, (s+1) L);
  // sensor i's block of segment s at 3 (N s + i).
  bool with_bias;
  std::size_t seg_len, n_seg;
  std::vector<double> bias;
  // The calibration (unless all of it is held), ChainCalibration::stacked()
  // order: joint j's r = [r_p; r_c] at 6 j, sensor i's b at 6 J + 3 i.
  bool calibrate;
  Eigen::VectorXd calib;
  std::deque<GaussianPriorCost<6>> r_priors;
  std::deque<ZeroMeanPrior> acc_bias_priors;
  std::deque<SubspacePriorCost> weak_bias_priors;
  /// Per joint and sample: the link residual's weight 1/sigma_k
  /// (linkWeights).
  std::vector<std::vector<double>> link_weight;
  /// Per joint: the biases' directions and their 1-sigma from the link
  /// (weakBiasDirections), and how many of them are held.
  std::vector<WeakBiasAnalysis> weak_bias;
  std::deque<LinkCost> links;
  std::deque<CalibratedLinkCost> calib_links;
  /// Each sensor's accelerometer lag [s] (SmootherOptions::estimate_acc_lag)
  /// and the rate of its specific force that the lag's term reads.
  bool with_lag;
  std::vector<double> lag;
  std::vector<Eigen::Matrix3Xd> y_rate;
  std::deque<LaggedLinkCost> lag_links;
  std::deque<ScalarPriorCost> lag_priors;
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

  static bool canCalibrate(const ChainInputs& in) {
    return std::all_of(in.sensors.begin(), in.sensors.end(),
                       [](const SensorSteps& s) { return !s.K.empty(); });
  }

  SmootherProblem(const ChainInputs& inputs, const std::vector<std::vector<Quat>>& q0,
                  const SmootherOptions& options)
      : in(inputs),
        opt(options),
        n(inputs.size()),
        N(inputs.sensors.size()),
        J(inputs.joints.size()),
        B(inputs.calibration.biasBlocks()),
        x(4 * N * n),
        with_bias(options.bias_segment_s > 0.0),
        seg_len(with_bias ? std::max<std::size_t>(
                                1, static_cast<std::size_t>(options.bias_segment_s / inputs.dt))
                          : n),
        n_seg(with_bias ? (n + seg_len - 1) / seg_len : 1),
        bias(3 * N * n_seg, 0.0),
        calibrate(options.calibrate && !(options.fix_r && options.fix_bias) && canCalibrate(inputs)),
        calib(inputs.calibration.stacked()),
        with_lag(calibrate && options.estimate_acc_lag),
        lag(N, 0.0),
        prior(q0.front().front().normalized(), 1.0 / options.init_sigma),
        loss(makeLoss(options.loss, options.loss_scale)),
        problem(problemOptions()) {
    for (std::size_t k = 0; k < n; ++k) {
      for (std::size_t i = 0; i < N; ++i) quatToWxyz(q0[i][k].normalized(), qp(i, k));
    }
  }

  double* qp(std::size_t sensor, std::size_t k) { return &x[4 * (N * k + sensor)]; }
  double* bp(std::size_t sensor, std::size_t k) { return &bias[3 * (N * (k / seg_len) + sensor)]; }
  double* rp(std::size_t joint) { return calib.data() + 6 * joint; }
  /// Bias block b (ChainJoint::bias_parent/bias_child).
  double* abp(std::size_t b) { return calib.data() + 6 * J + 3 * b; }

  /// The orientations on their manifold and the gyro-bias segments: a
  /// zero-mean prior on the first, a random walk between neighbours (or held
  /// at zero without segments).
  void addStateBlocks() {
    for (std::size_t k = 0; k < n; ++k) {
      for (std::size_t i = 0; i < N; ++i) problem.AddParameterBlock(qp(i, k), 4, &manifold);
    }
    for (std::size_t j = 0; j < n_seg * N; ++j) problem.AddParameterBlock(&bias[3 * j], 3);
    if (with_bias) {
      // The first segment's correction is relative to the bias the still
      // start measured: its error is that estimate's (SensorSteps::
      // gyr_bias_sigma) and the random walk's since, whose mean over the
      // segment [t0, t0 + L] (t0 this solve's offset in the trial) has
      // variance q^2 (t0 + L / 3). Without a still start bias_prior_sigma,
      // which also caps it.
      const double L = static_cast<double>(seg_len) * in.dt;
      const double q = opt.bias_random_walk;
      for (std::size_t i = 0; i < N; ++i) {
        const double s = opt.bias_prior_from_still ? in.sensors[i].gyr_bias_sigma : 0.0;
        const double sigma =
            s > 0.0 ? std::min(opt.bias_prior_sigma,
                               std::sqrt(s * s + q * q * (in.elapsed_s + L / 3.0)))
                    : opt.bias_prior_sigma;
        bias_priors.emplace_back(sigma);
        problem.AddResidualBlock(&bias_priors.back(), nullptr, &bias[3 * i]);
      }
      bias_steps.emplace_back(opt.bias_random_walk *
                              std::sqrt(static_cast<double>(seg_len) * in.dt));
      for (std::size_t j = 1; j < n_seg; ++j) {
        for (std::size_t i = 0; i < N; ++i) {
          problem.AddResidualBlock(&bias_steps.back(), nullptr, &bias[3 * (N * (j - 1) + i)],
                                   &bias[3 * (N * j + i)]);
        }
      }
    } else {
      for (std::size_t i = 0; i < N; ++i) problem.SetParameterBlockConstant(&bias[3 * i]);
    }
    problem.AddResidualBlock(&prior, nullptr, qp(0, 0));
  }

  /// Every link residual's weight: 1 / sqrt(sigma_j^2 + the variance the
  /// angular acceleration's error adds at that sample), the latter from the
  /// start calibration's r (linkDerivativeVariance) unless switched off.
  void linkWeights(const std::vector<double>& link_sigma) {
    link_weight.assign(J, std::vector<double>(n));
    for (std::size_t j = 0; j < J; ++j) {
      const ChainJoint& jt = in.joints[j];
      const SensorSteps &p = in.sensors[jt.parent], &ch = in.sensors[jt.child];
      const double s2 = link_sigma[j] * link_sigma[j];
      for (std::size_t k = 0; k < n; ++k) {
        const double v = opt.link_derivative_noise
                             ? linkDerivativeVariance(p.dw_err, in.calibration.r_parent[j],
                                                      ch.dw_err, in.calibration.r_child[j],
                                                      static_cast<Eigen::Index>(k))
                             : 0.0;
        link_weight[j][k] = 1.0 / std::sqrt(s2 + v);
      }
    }
  }

  /// The calibration blocks with their priors: zero-mean r (weak) and
  /// biases; a hinge's unobservable direction of a joint's r held at its
  /// start value; the directions of a joint's two biases that its link
  /// leaves undetermined (weakBiasDirections) held at their start values.
  /// Held parts are constant blocks.
  void addCalibrationBlocks() {
    if (!calibrate) return;
    for (std::size_t j = 0; j < J; ++j) {
      problem.AddParameterBlock(rp(j), 6);
      Eigen::Matrix<double, 6, 6> info = Eigen::Matrix<double, 6, 6>::Identity() /
                                         (opt.r_prior_sigma * opt.r_prior_sigma);
      Eigen::Matrix<double, 6, 1> c0 = Eigen::Matrix<double, 6, 1>::Zero();
      const auto& hinge = in.joints[j].hinge_direction;
      if (hinge && !opt.fix_r) {
        const Eigen::Matrix<double, 6, 1> v = hinge->normalized();
        info += v * v.transpose() / (opt.hinge_sigma * opt.hinge_sigma);
        // The prior's mean: zero across the axis, the start along it.
        c0 = v * v.dot(Eigen::Map<const Eigen::Matrix<double, 6, 1>>(rp(j)));
      }
      r_priors.emplace_back(c0, Eigen::Matrix<double, 6, 6>(info.llt().matrixU()));
      problem.AddResidualBlock(&r_priors.back(), nullptr, rp(j));
      if (opt.fix_r) problem.SetParameterBlockConstant(rp(j));
    }
    if (with_lag) {
      lag_priors.emplace_back(opt.acc_lag_prior_sigma_s);
      y_rate.resize(N);
      for (std::size_t i = 0; i < N; ++i) {
        const SensorSteps& st = in.sensors[i];
        y_rate[i] = st.y_rate.cols() == st.y.cols() ? st.y_rate : accelerometerRate(st.y, in.dt);
        problem.AddParameterBlock(&lag[i], 1);
        problem.AddResidualBlock(&lag_priors.back(), nullptr, &lag[i]);
      }
    }
    acc_bias_priors.emplace_back(opt.acc_bias_prior_sigma);
    for (std::size_t i = 0; i < B; ++i) {
      problem.AddParameterBlock(abp(i), 3);
      problem.AddResidualBlock(&acc_bias_priors.back(), nullptr, abp(i));
      if (opt.fix_bias) problem.SetParameterBlockConstant(abp(i));
    }
    if (opt.fix_bias || opt.weak_bias_sigma <= 0.0) return;
    std::vector<std::vector<Quat>> q(N, std::vector<Quat>(n));
    for (std::size_t k = 0; k < n; ++k) {
      for (std::size_t i = 0; i < N; ++i) q[i][k] = quatFromWxyz(qp(i, k)).normalized();
    }
    weak_bias.resize(J);
    for (std::size_t j = 0; j < J; ++j) {
      const ChainJoint& jt = in.joints[j];
      // Judged on the information of one minute at 100 Hz (6000 average
      // samples), so the rule moves neither with the rate (a reduced-rate
      // calibration solve sees every m-th link) nor with the trial's length
      // (the link's errors are correlated in time: more of the same motion
      // does not resolve a trade that the motion leaves open).
      weak_bias[j] = weakBiasDirections(in, j, q, link_weight[j],
                                        6000.0 / static_cast<double>(n), opt.weak_bias_sigma);
      if (weak_bias[j].held == 0) continue;
      Vec6 b0;
      b0 << Eigen::Map<const Vec3>(abp(jt.bias_parent)), Eigen::Map<const Vec3>(abp(jt.bias_child));
      const auto V = weak_bias[j].directions.rightCols(weak_bias[j].held);
      weak_bias_priors.emplace_back(b0, Mat6(V * V.transpose() / opt.weak_bias_hold_sigma));
      problem.AddResidualBlock(&weak_bias_priors.back(), nullptr, abp(jt.bias_parent),
                               abp(jt.bias_child));
    }
  }

  /// Per sample: every joint's link (paper eq. 4-5; robust loss) and every
  /// sensor's gyro dynamics between neighbours.
  void addSampleResiduals(const std::vector<double>& gyr_sigma) {
    std::vector<double> s_w(N);
    for (std::size_t i = 0; i < N; ++i) s_w[i] = 1.0 / (gyr_sigma[i] * in.dt);
    for (std::size_t k = 0; k < n; ++k) {
      const auto c = static_cast<Eigen::Index>(k);
      for (std::size_t j = 0; j < J; ++j) {
        const ChainJoint& jt = in.joints[j];
        const double s_link = link_weight[j][k];
        if (with_lag) {
          const SensorSteps &p = in.sensors[jt.parent], &ch = in.sensors[jt.child];
          lag_links.emplace_back(p.y.col(c) - jt.acc_offset_parent, y_rate[jt.parent].col(c), p.K[k],
                                 ch.y.col(c) - jt.acc_offset_child, y_rate[jt.child].col(c), ch.K[k],
                                 s_link);
          problem.AddResidualBlock(&lag_links.back(), loss.get(), qp(jt.parent, k), qp(jt.child, k),
                                   rp(j), abp(jt.bias_parent), abp(jt.bias_child), &lag[jt.parent],
                                   &lag[jt.child]);
        } else if (calibrate) {
          const SensorSteps &p = in.sensors[jt.parent], &ch = in.sensors[jt.child];
          calib_links.emplace_back(p.y.col(c) - jt.acc_offset_parent, p.K[k],
                                   ch.y.col(c) - jt.acc_offset_child, ch.K[k], s_link);
          problem.AddResidualBlock(&calib_links.back(), loss.get(), qp(jt.parent, k),
                                   qp(jt.child, k), rp(j), abp(jt.bias_parent), abp(jt.bias_child));
        } else {
          links.emplace_back(jt.a_parent.col(c), jt.a_child.col(c), s_link);
          problem.AddResidualBlock(&links.back(), loss.get(), qp(jt.parent, k), qp(jt.child, k));
        }
      }
      if (k > 0) {
        for (std::size_t i = 0; i < N; ++i) {
          dyn.emplace_back(in.sensors[i].phi[k], in.dt, s_w[i]);
          problem.AddResidualBlock(&dyn.back(), nullptr, qp(i, k - 1), qp(i, k), bp(i, k));
        }
      }
    }
  }

  ceres::Solver::Options solverOptions() {
    ceres::Solver::Options so;
    so.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
    so.sparse_linear_algebra_library_type = sparseLibrary(opt.sparse_library, calibrate, N);
    if (opt.banded_ordering) {
      auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
      for (std::size_t k = 0; k < n; ++k) {
        for (std::size_t i = 0; i < N; ++i) ordering->AddElementToGroup(qp(i, k), static_cast<int>(k));
      }
      // A segment's bias blocks right after the segment's last sample.
      for (std::size_t j = 0; j < n_seg; ++j) {
        const int g = static_cast<int>(std::min(n - 1, (j + 1) * seg_len - 1));
        for (std::size_t i = 0; i < N; ++i) ordering->AddElementToGroup(&bias[3 * (N * j + i)], g);
      }
      // The calibration touches every sample: last, so the factor stays
      // banded with one dense border.
      if (calibrate) {
        for (std::size_t j = 0; j < J; ++j) ordering->AddElementToGroup(rp(j), static_cast<int>(n));
        for (std::size_t i = 0; i < B; ++i) ordering->AddElementToGroup(abp(i), static_cast<int>(n));
        if (with_lag) {
          for (std::size_t i = 0; i < N; ++i) ordering->AddElementToGroup(&lag[i], static_cast<int>(n));
        }
      }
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

  /// Gauss-Newton covariance of the calibration at the solution,
  /// [(J^T J)^-1]_cc (the whitened Jacobian in the manifolds' tangent
  /// spaces, the robust loss's reweighting included, as Ceres evaluates
  /// it), in stacked order; held blocks get zero rows. Empty when it cannot
  /// be computed. J^T J is block-tridiagonal in time plus a border (gyro-bias
  /// segments, calibration): eliminating the samples in time order leaves
  /// the border's Schur complement, whose inverse holds the calibration's
  /// block. Equal to ceres::Covariance's sparse QR of J (tested) in under
  /// half its time (7-min gait, two windows at 50 Hz: 0.11-0.24 s against
  /// 0.51-0.60 s per window).
  Eigen::MatrixXd calibrationCovariance() {
    const auto tc = std::chrono::steady_clock::now();
    struct Block {
      double* p;
      int size;
      Eigen::Index offset;
    };
    std::vector<double*> blocks;
    for (std::size_t k = 0; k < n; ++k) {
      for (std::size_t i = 0; i < N; ++i) blocks.push_back(qp(i, k));
    }
    for (std::size_t j = 0; j < n_seg * N; ++j) {
      if (!problem.IsParameterBlockConstant(&bias[3 * j])) blocks.push_back(&bias[3 * j]);
    }
    std::vector<Block> free;
    for (std::size_t j = 0; j < J && !opt.fix_r; ++j) free.push_back({rp(j), 6, static_cast<Eigen::Index>(6 * j)});
    for (std::size_t i = 0; i < B && !opt.fix_bias; ++i) {
      free.push_back({abp(i), 3, static_cast<Eigen::Index>(6 * J + 3 * i)});
    }
    for (const Block& b : free) blocks.push_back(b.p);
    ceres::Problem::EvaluateOptions eo;
    eo.parameter_blocks = blocks;
    eo.apply_loss_function = true;
    ceres::CRSMatrix crs;
    Eigen::MatrixXd out;
    if (!problem.Evaluate(eo, nullptr, nullptr, nullptr, &crs)) {
      logger().warn("smoother{}: the calibration's covariance could not be computed",
                    opt.log_label);
      return out;
    }
    // J^T J in its structure: per sample a block of the N orientations
    // (3N tangent columns), coupled only to the neighbouring sample (the
    // gyro dynamics), and a border (gyro-bias segments, the calibration).
    const Eigen::Index w = static_cast<Eigen::Index>(3 * N), nx = w * static_cast<Eigen::Index>(n);
    const Eigen::Index B = crs.num_cols - nx;
    Eigen::Index m = 0;
    for (const Block& b : free) m += b.size;
    std::vector<Eigen::MatrixXd> D(n, Eigen::MatrixXd::Zero(w, w)), L(n, Eigen::MatrixXd::Zero(w, w)),
        Y(n, Eigen::MatrixXd::Zero(w, B));
    Eigen::MatrixXd S = Eigen::MatrixXd::Zero(B, B);
    for (int r = 0; r < crs.num_rows; ++r) {
      const auto r0 = static_cast<std::size_t>(crs.rows[static_cast<std::size_t>(r)]);
      const auto r1 = static_cast<std::size_t>(crs.rows[static_cast<std::size_t>(r) + 1]);
      for (std::size_t a = r0; a < r1; ++a) {
        const Eigen::Index ca = crs.cols[a];
        const double va = crs.values[a];
        for (std::size_t b = r0; b < r1; ++b) {
          const Eigen::Index cb = crs.cols[b];
          const double v = va * crs.values[b];
          if (ca < nx && cb < nx) {
            const Eigen::Index ka = ca / w, kb = cb / w;
            if (ka == kb) {
              D[static_cast<std::size_t>(ka)](ca % w, cb % w) += v;
            } else if (ka == kb + 1) {
              L[static_cast<std::size_t>(ka)](ca % w, cb % w) += v;  // block (k, k-1)
            }
          } else if (ca < nx) {
            Y[static_cast<std::size_t>(ca / w)](ca % w, cb - nx) += v;
          } else if (cb >= nx) {
            S(ca - nx, cb - nx) += v;
          }
        }
      }
    }
    // Block elimination of the samples in time order (block-tridiagonal
    // LDL^T): what remains on the border is its Schur complement, the
    // border's information with every orientation marginalised.
    Eigen::LLT<Eigen::MatrixXd> piv;
    bool ok = true;
    for (std::size_t k = 0; k < n && ok; ++k) {
      piv.compute(D[k]);
      ok = piv.info() == Eigen::Success;
      if (!ok) break;
      const Eigen::MatrixXd PiY = piv.solve(Y[k]);
      S.noalias() -= Y[k].transpose() * PiY;
      if (k + 1 < n) {
        const Eigen::MatrixXd PiLt = piv.solve(L[k + 1].transpose());
        D[k + 1].noalias() -= L[k + 1] * PiLt;
        Y[k + 1].noalias() -= L[k + 1] * PiY;
      }
    }
    Eigen::MatrixXd X;
    if (ok) {
      Eigen::LDLT<Eigen::MatrixXd> border(S);
      if (border.info() == Eigen::Success) X = border.solve(Eigen::MatrixXd::Identity(B, B));
    }
    if (X.size() == 0 || !X.allFinite()) {
      logger().warn("smoother{}: the calibration's covariance could not be computed",
                    opt.log_label);
      return out;
    }
    const Eigen::MatrixXd Ccal = X.bottomRightCorner(m, m);
    out = Eigen::MatrixXd::Zero(calib.size(), calib.size());
    Eigen::Index at = 0;
    for (const Block& a : free) {
      Eigen::Index bt = 0;
      for (const Block& b : free) {
        out.block(a.offset, b.offset, a.size, b.size) = Ccal.block(at, bt, a.size, b.size);
        bt += b.size;
      }
      at += a.size;
    }
    logger().info("smoother{}: calibration covariance in {:.3f} s", opt.log_label, seconds(tc));
    return out;
  }

  /// The same by ceres::Covariance (sparse QR of J): the reference the
  /// tests hold calibrationCovariance() to (SmootherOptions::covariance_by_ceres).
  Eigen::MatrixXd calibrationCovarianceCeres(int threads) {
    const auto tc = std::chrono::steady_clock::now();
    ceres::Covariance::Options co;
    co.num_threads = threads;
    co.algorithm_type = ceres::SPARSE_QR;
    ceres::Covariance cov(co);
    struct Block {
      double* p;
      int size;
      Eigen::Index offset;
    };
    std::vector<Block> free;
    for (std::size_t j = 0; j < J && !opt.fix_r; ++j) free.push_back({rp(j), 6, static_cast<Eigen::Index>(6 * j)});
    for (std::size_t i = 0; i < B && !opt.fix_bias; ++i) {
      free.push_back({abp(i), 3, static_cast<Eigen::Index>(6 * J + 3 * i)});
    }
    std::vector<std::pair<const double*, const double*>> pairs;
    for (std::size_t a = 0; a < free.size(); ++a) {
      for (std::size_t b = a; b < free.size(); ++b) pairs.emplace_back(free[a].p, free[b].p);
    }
    Eigen::MatrixXd out;
    if (cov.Compute(pairs, &problem)) {
      const auto M = calib.size();
      out = Eigen::MatrixXd::Zero(M, M);
      for (std::size_t a = 0; a < free.size(); ++a) {
        for (std::size_t b = a; b < free.size(); ++b) {
          Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> C(free[a].size,
                                                                                   free[b].size);
          cov.GetCovarianceBlock(free[a].p, free[b].p, C.data());
          out.block(free[a].offset, free[b].offset, free[a].size, free[b].size) = C;
          out.block(free[b].offset, free[a].offset, free[b].size, free[a].size) = C.transpose();
        }
      }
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
      res.calibration.setStacked(calib.data());
      res.calibrated = true;
    }
    if (with_lag) {
      res.acc_lag_s = lag;
      std::string ms;
      for (double l : lag) ms += (ms.empty() ? "" : " / ") + shortNumber(1e3 * l);
      logger().debug("smoother{}: accelerometer lags {} ms", opt.log_label, ms);
    }
    res.bias_correction.assign(N, {});
    if (with_bias) {
      for (std::size_t j = 0; j < n_seg; ++j) {
        for (std::size_t i = 0; i < N; ++i) {
          const double* b = &bias[3 * (N * j + i)];
          res.bias_correction[i].emplace_back(b[0], b[1], b[2]);
        }
      }
    }
    res.weak_bias = weak_bias;
    res.q_GS.assign(N, std::vector<Quat>(n));
    for (std::size_t k = 0; k < n; ++k) {
      for (std::size_t i = 0; i < N; ++i) res.q_GS[i][k] = quatFromWxyz(qp(i, k)).normalized();
    }
    const ChainCalibration& cal = res.calibration;
    for (std::size_t j = 0; j < J; ++j) {
      const ChainJoint& jt = in.joints[j];
      const SensorSteps &p = in.sensors[jt.parent], &ch = in.sensors[jt.child];
      const double thr = opt.loss_scale * res.link_sigma[j];
      for (std::size_t k = 0; k < n; ++k) {
        const auto c = static_cast<Eigen::Index>(k);
        Vec3 a1 = calibrate ? Vec3(p.y.col(c) - cal.acc_bias[jt.bias_parent] -
                                   jt.acc_offset_parent + p.K[k] * cal.r_parent[j])
                            : Vec3(jt.a_parent.col(c));
        Vec3 a2 = calibrate ? Vec3(ch.y.col(c) - cal.acc_bias[jt.bias_child] -
                                   jt.acc_offset_child + ch.K[k] * cal.r_child[j])
                            : Vec3(jt.a_child.col(c));
        if (with_lag) {
          a1 += lag[jt.parent] * y_rate[jt.parent].col(c);
          a2 += lag[jt.child] * y_rate[jt.child].col(c);
        }
        const Vec3 e = res.q_GS[jt.parent][k] * a1 - res.q_GS[jt.child][k] * a2;
        if (e.norm() > thr) ++res.outliers;
      }
    }
  }
};

/// The solver's summary into `res`, and the decision "converged": Ceres
/// converged, the monitor stopped on the angle change, or the iteration
/// limit came while the last iteration moved no angle by what matters.
/// Throws EstimationError otherwise.
void judgeSolve(const ceres::Solver::Summary& summary, const ProgressMonitor& progress,
                const SmootherOptions& opt, SmootherResult& res) {
  if (progress.interrupted()) throw Interrupted();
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
  const double last_change = progress.lastChangeDeg();  // infinite: no step taken
  res.last_angle_change_deg = std::isfinite(last_change) ? last_change : 0.0;
  if (summary.termination_type == ceres::USER_SUCCESS) res.message = progress.reason();
  if (!res.converged && summary.termination_type == ceres::NO_CONVERGENCE &&
      last_change < opt.accept_angle_change_deg) {
    // The cost still creeps, but the angles no longer move by what matters.
    res.message = "stopped after " + std::to_string(res.iterations) +
                  " iterations; the last changed no angle by more than " +
                  shortNumber(res.last_angle_change_deg) + " deg";
    logger().warn("smoother{}: {}", opt.log_label, res.message);
    res.converged = true;
  }
  logger().debug("{}", summary.BriefReport());
  logger().trace("{}", summary.FullReport());
  logger().info("smoother{}: {} after {} iterations, cost {:.6e} -> {:.6e}, {:.3f} s",
                opt.log_label, res.termination, res.iterations, res.initial_cost, res.final_cost,
                res.time_setup_s + res.time_solve_s);
  if (!summary.IsSolutionUsable() || !std::isfinite(summary.final_cost)) {
    // Ceres's "unrecoverable non-numeric causes": the factorisation's memory.
    const bool memory = summary.message.find("non-numeric") != std::string::npos;
    throw EstimationError("the smoother failed: " + summary.message +
                          (memory ? " (most likely out of memory: an hour at 100 Hz needs about "
                                    "1.2 GB; allow more (ulimit -v) or cut the trial)"
                                  : ""));
  }
  if (!res.converged) {
    throw EstimationError("the smoother did not converge in " + std::to_string(res.iterations) +
                              " iterations (" + summary.message +
                              "); allow more iterations (max_iterations), or check the input",
                          Setting::MaxIterations);
  }
}

}  // namespace

SmootherResult runSmoother(const ChainInputs& in, const std::vector<double>& gyr_noise,
                           const std::vector<std::vector<Quat>>& q0, const SmootherOptions& opt) {
  if (opt.bias_segment_s > 0.0 && opt.bias_segment_s < kMinBiasSegment) {
    // A bias block per few samples: memory and time grow without bound
    // (0.01 s on a 40-s trial passed 2.3 GB), and the bias would absorb motion.
    throw InputError::badSetting(
        Setting::BiasSegment, "bias_segment_s " + shortNumber(opt.bias_segment_s) +
                                  " s: gyro-bias segments must be at least " +
                                  shortNumber(kMinBiasSegment) + " s long (a bias drifts over minutes)");
  }
  const auto t0 = std::chrono::steady_clock::now();
  std::optional<StageTimer> stage(std::in_place, "smoother: problem set-up");
  SmootherResult res;
  for (std::size_t j = 0; j < in.joints.size(); ++j) {
    double s = !opt.link_sigmas.empty() ? opt.link_sigmas[j]
               : opt.link_sigma > 0.0   ? opt.link_sigma
                                        : robustLinkSigma(in, j, q0);
    // A floor keeps a noise-free (simulated) trial well conditioned.
    res.link_sigma.push_back(std::max(s, 1e-3));
  }
  for (double g : gyr_noise) res.gyr_sigma.push_back(std::max(g, 1e-5));
  std::string sig_link, sig_gyr;
  for (double s : res.link_sigma) sig_link += fmt::format("{}{:.4f}", sig_link.empty() ? "" : "/", s);
  for (double s : res.gyr_sigma) sig_gyr += fmt::format("{}{:.4g}", sig_gyr.empty() ? "" : "/", s);
  logger().info("smoother: {} samples, {} sensors, link sigma {} m/s^2, gyro sigma {} rad/s",
                in.size(), in.sensors.size(), sig_link, sig_gyr);

  SmootherProblem p(in, q0, opt);
  p.addStateBlocks();
  p.linkWeights(res.link_sigma);
  p.addCalibrationBlocks();
  p.addSampleResiduals(res.gyr_sigma);
  ceres::Solver::Options so = p.solverOptions();
  ProgressMonitor progress(p.x, in, p.calibrate ? p.calib.data() : nullptr, opt.min_cost_decrease,
                           opt.max_angle_change_deg, opt.log_label);
  so.callbacks.push_back(&progress);
  res.time_setup_s = seconds(t0);

  stage.reset();
  ceres::Solver::Summary summary;
  stage.emplace(p.calibrate ? "smoother: calibration solve" : "smoother: orientation solve");
  ceres::Solve(so, &p.problem, &summary);
  stage.reset();
  judgeSolve(summary, progress, opt, res);
  if (p.calibrate && opt.covariance) {
    const StageTimer timer("smoother: calibration covariance");
    res.calibration_covariance = opt.covariance_by_ceres ? p.calibrationCovarianceCeres(so.num_threads)
                                                         : p.calibrationCovariance();
  }
  p.extract(res);
  return res;
}

void combineCalibrations(const std::vector<ChainCalibration>& cals,
                         const std::vector<Eigen::MatrixXd>& covs, ChainCalibration* out,
                         Eigen::MatrixXd* out_cov) {
  *out = cals.front();
  const auto M = static_cast<Eigen::Index>(out->dim());
  const bool weighted = std::all_of(covs.begin(), covs.end(), [M](const Eigen::MatrixXd& c) {
    return c.rows() == M && c.cols() == M && c.allFinite();
  });
  Eigen::VectorXd plain = Eigen::VectorXd::Zero(M);
  for (const auto& c : cals) plain += c.stacked() / static_cast<double>(cals.size());
  if (!weighted) {
    out->setStacked(plain.data());
    out_cov->resize(0, 0);
    return;
  }
  // Information-weighted mean: sum L_i c_i / sum L_i with L_i the
  // (pseudo-)inverse of window i's covariance (held parts have no
  // information). Overlapping margins count twice: slightly optimistic.
  auto pinv = [M](const Eigen::MatrixXd& C) {
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(C);
    const double top = eig.eigenvalues().maxCoeff();
    Eigen::VectorXd inv = Eigen::VectorXd::Zero(M);
    for (Eigen::Index i = 0; i < M; ++i) {
      if (eig.eigenvalues()[i] > 1e-12 * top) inv[i] = 1.0 / eig.eigenvalues()[i];
    }
    return Eigen::MatrixXd(eig.eigenvectors() * inv.asDiagonal() * eig.eigenvectors().transpose());
  };
  Eigen::MatrixXd info = Eigen::MatrixXd::Zero(M, M);
  Eigen::VectorXd weighted_sum = Eigen::VectorXd::Zero(M);
  for (std::size_t i = 0; i < cals.size(); ++i) {
    const Eigen::MatrixXd L = pinv(covs[i]);
    info += L;
    weighted_sum += L * cals[i].stacked();
  }
  const Eigen::MatrixXd C = pinv(info);
  Eigen::VectorXd mean = C * weighted_sum;
  // Held parts (no information anywhere): the plain mean.
  for (Eigen::Index i = 0; i < M; ++i) {
    if (info(i, i) <= 0.0) mean[i] = plain[i];
  }
  out->setStacked(mean.data());
  *out_cov = C;
}

ChainInputs sliceChainInputs(const ChainInputs& in, std::size_t begin, std::size_t end) {
  ChainInputs out;
  out.dt = in.dt;
  out.calibration = in.calibration;
  out.elapsed_s = in.elapsed_s + static_cast<double>(begin) * in.dt;
  const auto b = static_cast<Eigen::Index>(begin), m = static_cast<Eigen::Index>(end - begin);
  auto cut = [&](const auto& v) {
    return std::decay_t<decltype(v)>(v.begin() + b, v.begin() + b + m);
  };
  for (const SensorSteps& s : in.sensors) {
    SensorSteps o;
    o.y = s.y.middleCols(b, m);
    if (!s.K.empty()) o.K = cut(s.K);
    if (s.dw_err.cols() > 0) o.dw_err = s.dw_err.middleCols(b, m);
    if (s.y_rate.cols() == s.y.cols()) o.y_rate = s.y_rate.middleCols(b, m);
    o.phi = cut(s.phi);
    o.dq = cut(s.dq);
    o.gyr_bias_sigma = s.gyr_bias_sigma;
    // The first sample of a slice has no step into it.
    o.phi[0] = Vec3::Zero();
    o.dq[0] = Quat::Identity();
    out.sensors.push_back(std::move(o));
  }
  for (const ChainJoint& j : in.joints) {
    ChainJoint o = j;
    o.a_parent = j.a_parent.middleCols(b, m);
    o.a_child = j.a_child.middleCols(b, m);
    out.joints.push_back(std::move(o));
  }
  return out;
}

ChainInputs decimateChainInputs(const ChainInputs& in, std::size_t m) {
  ChainInputs out;
  const std::size_t n = in.size();
  const std::size_t nd = m > 0 ? (n + m - 1) / m : 0;
  const auto ndc = static_cast<Eigen::Index>(nd);
  out.dt = in.dt * static_cast<double>(m);
  out.calibration = in.calibration;
  out.elapsed_s = in.elapsed_s;
  for (const SensorSteps& s : in.sensors) {
    SensorSteps o;
    o.gyr_bias_sigma = s.gyr_bias_sigma;
    o.y.resize(3, ndc);
    // A given rate is the full rate's (not the reduced samples' difference).
    const bool rate = s.y_rate.cols() == s.y.cols();
    if (rate) o.y_rate.resize(3, ndc);
    if (!s.K.empty()) o.K.resize(nd);
    if (s.dw_err.cols() > 0) o.dw_err.resize(3, ndc);
    o.phi.assign(nd, Vec3::Zero());
    o.dq.assign(nd, Quat::Identity());
    for (std::size_t j = 0; j < nd; ++j) {
      const std::size_t k = j * m;
      o.y.col(static_cast<Eigen::Index>(j)) = s.y.col(static_cast<Eigen::Index>(k));
      if (rate) o.y_rate.col(static_cast<Eigen::Index>(j)) = s.y_rate.col(static_cast<Eigen::Index>(k));
      if (!s.K.empty()) o.K[j] = s.K[k];
      if (s.dw_err.cols() > 0) {
        o.dw_err.col(static_cast<Eigen::Index>(j)) = s.dw_err.col(static_cast<Eigen::Index>(k));
      }
      if (j > 0) {
        // The m steps (k - m, k] composed: q_k = q_{k-m} dq_{k-m+1} ... dq_k.
        Quat d = Quat::Identity();
        for (std::size_t i = k - m + 1; i <= k; ++i) d = d * s.dq[i];
        o.dq[j] = d.normalized();
        o.phi[j] = quatLog(o.dq[j]);
      }
    }
    out.sensors.push_back(std::move(o));
  }
  for (const ChainJoint& jt : in.joints) {
    ChainJoint o = jt;
    o.a_parent.resize(3, ndc);
    o.a_child.resize(3, ndc);
    for (std::size_t j = 0; j < nd; ++j) {
      const auto c = static_cast<Eigen::Index>(j * m), cj = static_cast<Eigen::Index>(j);
      o.a_parent.col(cj) = jt.a_parent.col(c);
      o.a_child.col(cj) = jt.a_child.col(c);
    }
    out.joints.push_back(std::move(o));
  }
  return out;
}

namespace {

/// Full rate from a solution at every m-th sample: between two reduced
/// samples, the orientation carried forward from the earlier one and
/// backward from the later one along the gyro steps, blended in proportion
/// to the distance (slerp), so the two meet without a jump. One sensor.
std::vector<Quat> interpolateAlongGyro(const std::vector<Quat>& dq, std::size_t m,
                                       const std::vector<Quat>& red) {
  const std::size_t n = dq.size();
  std::vector<Quat> s(n, Quat::Identity());
  const std::size_t nd = red.size();
  for (std::size_t j = 0; j < nd; ++j) {
    const std::size_t k0 = j * m, k1 = std::min(n - 1, (j + 1) * m);
    s[k0] = red[j];
    if (j + 1 >= nd) {  // the tail after the last reduced sample: carried forward
      for (std::size_t k = k0 + 1; k < n; ++k) s[k] = (s[k - 1] * dq[k]).normalized();
      break;
    }
    Quat f = s[k0];
    std::vector<Quat> b(k1 - k0 + 1);
    b.back() = red[j + 1];
    for (std::size_t k = k1; k > k0 + 1; --k) b[k - 1 - k0] = (b[k - k0] * dq[k].conjugate()).normalized();
    for (std::size_t k = k0 + 1; k < k1; ++k) {
      f = (f * dq[k]).normalized();
      const double w = static_cast<double>(k - k0) / static_cast<double>(k1 - k0);
      s[k] = f.slerp(w, b[k - k0]).normalized();
    }
  }
  return s;
}

/// The smoother on every m-th sample of `in` (the gyro steps between composed:
/// their noise adds up, sigma sqrt(m) per composed step), its solution then
/// interpolated along the gyro to every sample. `ro` is solved as it is.
SmootherResult solveReduced(const ChainInputs& in, const std::vector<double>& gyr_noise,
                            const std::vector<std::vector<Quat>>& q0, SmootherOptions ro,
                            std::size_t m, const std::string& what) {
  const ChainInputs dec = decimateChainInputs(in, m);
  std::vector<std::vector<Quat>> start(q0.size(), std::vector<Quat>(dec.size()));
  for (std::size_t i = 0; i < q0.size(); ++i) {
    for (std::size_t j = 0; j < dec.size(); ++j) start[i][j] = q0[i][j * m];
  }
  ro.log_label += " [" + what + " " + shortNumber(1.0 / dec.dt) + " Hz]";
  const double sm = std::sqrt(static_cast<double>(m));
  std::vector<double> noise = gyr_noise;
  for (double& g : noise) g *= sm;
  SmootherResult red = runSmootherWindowed(dec, noise, start, ro);
  for (std::size_t i = 0; i < red.q_GS.size(); ++i) {
    red.q_GS[i] = interpolateAlongGyro(in.sensors[i].dq, m, red.q_GS[i]);
  }
  return red;
}

/// High rates: the smoother at every m-th sample (the gyro steps between
/// composed, m = the smallest that brings the rate to max_rate_hz at most),
/// then interpolated along the gyro. At 1 kHz the link's samples are a
/// tenfold oversampling of what body motion holds, and a full-rate problem
/// costs ten times the time and memory.
SmootherResult smoothDecimated(const ChainInputs& in, const std::vector<double>& gyr_noise,
                               const std::vector<std::vector<Quat>>& q0, const SmootherOptions& opt,
                               std::size_t m) {
  SmootherOptions ro = opt;
  ro.max_rate_hz = 0.0;
  SmootherResult red = solveReduced(in, gyr_noise, q0, ro, m, "at");
  red.solved_rate_hz = 1.0 / (in.dt * static_cast<double>(m));
  return red;
}

/// The calibration from a smoother at a reduced rate: every m-th sample's
/// link, the gyro steps between composed (their noise adds up: sigma sqrt(m)
/// per composed step). Then the full-rate smoother with the calibration held,
/// started from the reduced solution carried along the gyro steps.
/// The calibration's border in the normal equations (columns touching
/// every sample) makes each factorisation several times dearer; at 25 Hz
/// the constants r and b are still determined by thousands of samples.
SmootherResult calibrateReduced(const ChainInputs& in, const std::vector<double>& gyr_noise,
                                const std::vector<std::vector<Quat>>& q0,
                                const SmootherOptions& opt, std::size_t m) {
  SmootherOptions ro = opt;
  ro.calibration_rate_hz = 0.0;  // solve this one as it is
  SmootherResult red = solveReduced(in, gyr_noise, q0, ro, m, "calibration at");
  red.calibration_iterations = red.iterations;
  red.calibration_rate_hz = 1.0 / (in.dt * static_cast<double>(m));
  if (!opt.refine_full_rate) return red;
  ChainInputs full = in;
  full.recalibrate(red.calibration);
  SmootherOptions fo = opt;
  fo.calibrate = false;
  SmootherResult res = runSmootherWindowed(full, gyr_noise, red.q_GS, fo);
  res.calibration = red.calibration;
  res.calibration_covariance = red.calibration_covariance;
  res.acc_lag_s = red.acc_lag_s;
  res.weak_bias = red.weak_bias;
  res.calibrated = true;
  res.calibration_iterations = red.iterations;
  res.calibration_rate_hz = red.calibration_rate_hz;
  return res;
}

}  // namespace

SmootherResult runSmootherWindowed(const ChainInputs& in, const std::vector<double>& gyr_noise,
                                   const std::vector<std::vector<Quat>>& q0,
                                   const SmootherOptions& opt) {
  const std::size_t n = in.size();
  if (opt.max_rate_hz > 0.0 && 1.0 / in.dt > opt.max_rate_hz * (1.0 + 1e-9)) {
    const auto m = static_cast<std::size_t>(std::ceil(1.0 / (in.dt * opt.max_rate_hz) - 1e-9));
    if (m >= 2) return smoothDecimated(in, gyr_noise, q0, opt, m);
  }
  if (opt.calibrate && !(opt.fix_r && opt.fix_bias) && opt.calibration_rate_hz > 0.0 &&
      SmootherProblem::canCalibrate(in)) {
    // (A step from time stamps can be a hair above the nominal one: 100 Hz
    // must still give every second sample for 50 Hz.)
    const auto m =
        static_cast<std::size_t>(std::floor(1.0 / (in.dt * opt.calibration_rate_hz) + 1e-6));
    if (m >= 2) return calibrateReduced(in, gyr_noise, q0, opt, m);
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
  if (n_win <= 1) return runSmoother(in, gyr_noise, q0, opt);

  // One link sigma per joint for the whole trial, from the starting point.
  SmootherOptions wopt = opt;
  if (wopt.link_sigmas.empty()) {
    for (std::size_t j = 0; j < in.joints.size(); ++j) {
      wopt.link_sigmas.push_back(wopt.link_sigma > 0.0 ? wopt.link_sigma
                                                       : std::max(robustLinkSigma(in, j, q0), 1e-3));
    }
  }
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
  const std::size_t N = in.sensors.size();
  parallelFor(n_win, workers, [&](std::size_t i) {
    Window& w = wins[i];
    SmootherOptions o = wopt;
    o.log_label = " [window " + std::to_string(i + 1) + "/" + std::to_string(n_win) + "]";
    std::vector<std::vector<Quat>> start(N);
    for (std::size_t s = 0; s < N; ++s) {
      start[s].assign(q0[s].begin() + static_cast<long>(w.w0), q0[s].begin() + static_cast<long>(w.w1));
    }
    w.r = runSmoother(sliceChainInputs(in, w.w0, w.w1), gyr_noise, start, o);
  });

  SmootherResult total;
  total.q_GS.assign(N, std::vector<Quat>(n));
  total.bias_correction.assign(N, {});
  total.windows = static_cast<int>(n_win);
  total.converged = true;
  for (std::size_t i = 0; i < n_win; ++i) {
    const Window& w = wins[i];
    // Match this window's global frame to the previous one at the join.
    Quat C = Quat::Identity();
    if (i > 0) C = total.q_GS[0][w.c0 - 1] * w.r.q_GS[0][w.c0 - 1 - w.w0].conjugate();
    for (std::size_t s = 0; s < N; ++s) {
      for (std::size_t k = w.c0; k < w.c1; ++k) {
        total.q_GS[s][k] = (C * w.r.q_GS[s][k - w.w0]).normalized();
      }
      total.bias_correction[s].insert(total.bias_correction[s].end(),
                                      w.r.bias_correction[s].begin(), w.r.bias_correction[s].end());
    }
    total.iterations += w.r.iterations;
    total.initial_cost += w.r.initial_cost;
    total.final_cost += w.r.final_cost;
    total.converged = total.converged && w.r.converged;
    total.termination = w.r.termination;
    total.message = w.r.message;
    total.link_sigma = w.r.link_sigma;
    total.gyr_sigma = w.r.gyr_sigma;
    total.outliers += w.r.outliers;
    // Per joint, the window that held the most bias directions.
    if (total.weak_bias.empty()) total.weak_bias = w.r.weak_bias;
    for (std::size_t j = 0; j < std::min(total.weak_bias.size(), w.r.weak_bias.size()); ++j) {
      if (w.r.weak_bias[j].held > total.weak_bias[j].held) total.weak_bias[j] = w.r.weak_bias[j];
    }
    total.time_setup_s += w.r.time_setup_s;
    total.time_solve_s += w.r.time_solve_s;
    total.time_linear_solver_s += w.r.time_linear_solver_s;
    total.time_jacobian_s += w.r.time_jacobian_s;
    total.time_preprocessor_s += w.r.time_preprocessor_s;
    total.last_angle_change_deg = std::max(total.last_angle_change_deg, w.r.last_angle_change_deg);
    if (!w.r.acc_lag_s.empty()) {
      total.acc_lag_s.resize(N, 0.0);
      const double share = static_cast<double>(w.c1 - w.c0) / static_cast<double>(n);
      for (std::size_t s = 0; s < N; ++s) total.acc_lag_s[s] += share * w.r.acc_lag_s[s];
    }
  }
  total.calibration = in.calibration;
  if (wins.front().r.calibrated) {
    std::vector<ChainCalibration> cals;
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
