#include "jointkin/estimation/smoother.hpp"

#include <ceres/ceres.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <deque>
#include <exception>
#include <thread>

#include "jointkin/error.hpp"
#include "jointkin/estimation/smoother_residuals.hpp"

namespace jointkin {

namespace {

/// Logs every iteration at info level (cost, step, time), and stops once a
/// successful iteration lowers the cost (1/2 chi^2 of the whitened
/// residuals) by less than `min_decrease`: a log-likelihood gain below one
/// unit moves the estimate by far less than its own uncertainty. On recorded
/// trials the smoother otherwise creeps along a flat valley of the gyro-bias
/// corrections for tens of iterations without changing the angles.
class ProgressLogger final : public ceres::IterationCallback {
 public:
  ProgressLogger(double min_decrease, std::string label)
      : min_decrease_(min_decrease), label_(std::move(label)) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary& s) override {
    spdlog::info("smoother{}: iteration {:2d}: cost {:.6e}, change {:+.3e}, step {:.2e}, {:.3f} s",
                 label_, s.iteration, s.cost, -s.cost_change, s.step_norm,
                 s.cumulative_time_in_seconds);
    if (s.iteration > 0 && s.step_is_successful && s.cost_change < min_decrease_) {
      return ceres::SOLVER_TERMINATE_SUCCESSFULLY;
    }
    return ceres::SOLVER_CONTINUE;
  }

 private:
  const double min_decrease_;
  const std::string label_;
};

std::unique_ptr<ceres::LossFunction> makeLoss(const std::string& name, double scale) {
  if (name == "huber") return std::make_unique<ceres::HuberLoss>(scale);
  if (name == "cauchy") return std::make_unique<ceres::CauchyLoss>(scale);
  if (name == "none") return nullptr;
  throw InputError("--loss", 0, 0, "unknown loss '" + name + "' (use huber, cauchy or none)");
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
  if (comps.empty()) return 0.0;
  auto mid = comps.begin() + static_cast<long>(comps.size() / 2);
  std::nth_element(comps.begin(), mid, comps.end());
  return 1.4826 * *mid;
}

SmootherResult runSmoother(const LinkInputs& in, double gyr_noise1, double gyr_noise2,
                           const std::vector<Quat>& q1_0, const std::vector<Quat>& q2_0,
                           const SmootherOptions& opt) {
  const auto t0 = std::chrono::steady_clock::now();
  const std::size_t n = in.size();
  SmootherResult res;
  res.link_sigma = opt.link_sigma > 0.0 ? opt.link_sigma : robustLinkSigma(in, q1_0, q2_0);
  // A floor keeps a noise-free (simulated) trial well conditioned.
  res.link_sigma = std::max(res.link_sigma, 1e-3);
  res.gyr_sigma1 = std::max(gyr_noise1, 1e-5);
  res.gyr_sigma2 = std::max(gyr_noise2, 1e-5);
  spdlog::info("smoother: {} samples, link sigma {:.4f} m/s^2, gyro sigma {:.4g}/{:.4g} rad/s", n,
               res.link_sigma, res.gyr_sigma1, res.gyr_sigma2);

  // All quaternions in one array: sample t holds q_GS1 at 8t, q_GS2 at 8t+4.
  std::vector<double> x(8 * n);
  for (std::size_t k = 0; k < n; ++k) {
    quatToWxyz(q1_0[k].normalized(), &x[8 * k]);
    quatToWxyz(q2_0[k].normalized(), &x[8 * k + 4]);
  }
  auto q1p = [&](std::size_t k) { return &x[8 * k]; };
  auto q2p = [&](std::size_t k) { return &x[8 * k + 4]; };

  // Cost functions live in deques (stable addresses, few allocations) that
  // the problem does not own.
  std::deque<LinkCost> links;
  std::deque<DynamicsCost> dyn;
  std::deque<RandomWalkStep> bias_steps;
  std::deque<ZeroMeanPrior> bias_priors;
  // Gyro-bias corrections: segment j covers samples [j L, (j+1) L).
  const bool with_bias = opt.bias_segment_s > 0.0;
  const std::size_t seg_len =
      with_bias ? std::max<std::size_t>(1, static_cast<std::size_t>(opt.bias_segment_s / in.dt))
                : n;
  const std::size_t n_seg = with_bias ? (n + seg_len - 1) / seg_len : 1;
  std::vector<double> bias(6 * n_seg, 0.0);  // segment j: sensor 1 at 6j, sensor 2 at 6j+3
  auto bp = [&](int sensor, std::size_t k) { return &bias[6 * (k / seg_len) + 3 * sensor]; };
  const double s_link = 1.0 / res.link_sigma;
  const double s_w1 = 1.0 / (res.gyr_sigma1 * in.dt), s_w2 = 1.0 / (res.gyr_sigma2 * in.dt);
  OrientationPriorCost prior(q1_0.front().normalized(), 1.0 / opt.init_sigma);
  ceres::QuaternionManifold manifold;
  const auto loss = makeLoss(opt.loss, opt.loss_scale);

  ceres::Problem::Options po;
  po.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  po.disable_all_safety_checks = true;
  ceres::Problem problem(po);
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
    bias_steps.emplace_back(opt.bias_random_walk * std::sqrt(static_cast<double>(seg_len) * in.dt));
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
  for (std::size_t k = 0; k < n; ++k) {
    const auto c = static_cast<Eigen::Index>(k);
    links.emplace_back(in.a1.col(c), in.a2.col(c), s_link);
    problem.AddResidualBlock(&links.back(), loss.get(), q1p(k), q2p(k));
    if (k > 0) {
      dyn.emplace_back(in.phi1[k], in.dt, s_w1);
      problem.AddResidualBlock(&dyn.back(), nullptr, q1p(k - 1), q1p(k), bp(0, k));
      dyn.emplace_back(in.phi2[k], in.dt, s_w2);
      problem.AddResidualBlock(&dyn.back(), nullptr, q2p(k - 1), q2p(k), bp(1, k));
    }
  }

  ceres::Solver::Options so;
  so.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  so.sparse_linear_algebra_library_type = opt.sparse_library == "eigen"      ? ceres::EIGEN_SPARSE
                                          : opt.sparse_library == "cxsparse" ? ceres::CX_SPARSE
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
  ProgressLogger progress(opt.min_cost_decrease, opt.log_label);
  so.callbacks.push_back(&progress);
  res.time_setup_s = seconds(t0);

  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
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
  if (summary.termination_type == ceres::USER_SUCCESS) {
    res.message = "cost decrease below " + std::to_string(opt.min_cost_decrease) +
                  " (1/2 chi^2 units) in the last iteration";
  }
  spdlog::debug("{}", summary.BriefReport());
  spdlog::info("smoother{}: {} after {} iterations, cost {:.6e} -> {:.6e}, {:.3f} s", opt.log_label,
               res.termination, res.iterations, res.initial_cost, res.final_cost,
               res.time_setup_s + res.time_solve_s);
  if (!summary.IsSolutionUsable() || !std::isfinite(summary.final_cost)) {
    throw EstimationError("the smoother failed: " + summary.message);
  }
  if (!res.converged) {
    throw EstimationError("the smoother did not converge in " + std::to_string(res.iterations) +
                          " iterations (" + summary.message +
                          "); try --max-iterations, or check the input");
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
  for (std::size_t k = 0; k < n; ++k) {
    res.q_GS1[k] = quatFromWxyz(q1p(k)).normalized();
    res.q_GS2[k] = quatFromWxyz(q2p(k)).normalized();
    const auto c = static_cast<Eigen::Index>(k);
    const Vec3 e = res.q_GS1[k] * Vec3(in.a1.col(c)) - res.q_GS2[k] * Vec3(in.a2.col(c));
    if (e.norm() > thr) ++res.outliers;
  }
  return res;
}

LinkInputs sliceLinkInputs(const LinkInputs& in, std::size_t begin, std::size_t end) {
  LinkInputs out;
  out.dt = in.dt;
  const auto b = static_cast<Eigen::Index>(begin), m = static_cast<Eigen::Index>(end - begin);
  out.a1 = in.a1.middleCols(b, m);
  out.a2 = in.a2.middleCols(b, m);
  auto cut = [&](const auto& v) {
    return std::decay_t<decltype(v)>(v.begin() + b, v.begin() + b + m);
  };
  out.phi1 = cut(in.phi1);
  out.phi2 = cut(in.phi2);
  out.dq1 = cut(in.dq1);
  out.dq2 = cut(in.dq2);
  // The first sample of a slice has no step into it.
  out.phi1[0] = out.phi2[0] = Vec3::Zero();
  out.dq1[0] = out.dq2[0] = Quat::Identity();
  return out;
}

SmootherResult runSmootherWindowed(const LinkInputs& in, double gyr_noise1, double gyr_noise2,
                                   const std::vector<Quat>& q1_0, const std::vector<Quat>& q2_0,
                                   const SmootherOptions& opt) {
  const std::size_t n = in.size();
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
    std::exception_ptr error;
  };
  std::vector<Window> wins(n_win);
  for (std::size_t i = 0; i < n_win; ++i) {
    Window& w = wins[i];
    w.c0 = i * n / n_win;
    w.c1 = (i + 1) * n / n_win;
    w.w0 = w.c0 > margin ? w.c0 - margin : 0;
    w.w1 = std::min(n, w.c1 + margin);
  }
  spdlog::info("smoother: {} windows of ~{:.0f} s (+{:.0f} s margins), {} at a time", n_win,
               static_cast<double>(n) / static_cast<double>(n_win) * in.dt, opt.margin_s, workers);
  std::atomic<std::size_t> next{0};
  auto work = [&]() {
    for (std::size_t i; (i = next++) < n_win;) {
      Window& w = wins[i];
      try {
        SmootherOptions o = wopt;
        o.log_label = " [window " + std::to_string(i + 1) + "/" + std::to_string(n_win) + "]";
        const std::vector<Quat> a(q1_0.begin() + static_cast<long>(w.w0),
                                  q1_0.begin() + static_cast<long>(w.w1));
        const std::vector<Quat> b(q2_0.begin() + static_cast<long>(w.w0),
                                  q2_0.begin() + static_cast<long>(w.w1));
        w.r = runSmoother(sliceLinkInputs(in, w.w0, w.w1), gyr_noise1, gyr_noise2, a, b, o);
      } catch (...) {
        w.error = std::current_exception();
      }
    }
  };
  std::vector<std::thread> pool;
  for (unsigned t = 1; t < workers; ++t) pool.emplace_back(work);
  work();
  for (auto& t : pool) t.join();
  for (const auto& w : wins) {
    if (w.error) std::rethrow_exception(w.error);
  }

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
  }
  return total;
}

}  // namespace jointkin
