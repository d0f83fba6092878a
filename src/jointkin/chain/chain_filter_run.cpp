// jointkin: the chain filter's run over a trial (chain_estimator.hpp).
#include <Eigen/Cholesky>
#include <algorithm>
#include <chrono>
#include <cmath>

#include "jointkin/chain/chain_estimator.hpp"
#include "jointkin/error.hpp"
#include "jointkin/estimation/chain_filter.hpp"
#include "jointkin/estimation/stream_filter.hpp"
#include "jointkin/io/text_file.hpp"
#include "jointkin/log.hpp"
#include "jointkin/model/integrate.hpp"
#include "jointkin/model/joint_center_accel.hpp"
#include "jointkin/model/preprocess.hpp"
#include "jointkin/parallel.hpp"

namespace jointkin {

namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

/// What the per-sample loop reads and writes.
struct ChainFilterData {
  double dt = 0.0;
  std::size_t stride = 1;
  std::vector<Eigen::Matrix3Xd> w;  // per sensor: bias-corrected rates [rad/s]
  const std::vector<Eigen::Matrix3Xd>* acc = nullptr;
  std::vector<FilterLink> links;
  /// Every joint's r, stacked [r_parent,0; r_child,0; r_parent,1; ...] (the
  /// refits' vector; ChainCalibration's order) [m].
  Eigen::VectorXd r;
  std::vector<Vec3> b_parent, b_child;  // per joint
  Vec3 rParent(std::size_t j) const { return r.segment<3>(6 * static_cast<Eigen::Index>(j)); }
  Vec3 rChild(std::size_t j) const { return r.segment<3>(6 * static_cast<Eigen::Index>(j) + 3); }
  std::vector<double> gyr_noise;
  std::vector<Quat> q0;
  std::size_t root = 0;
  FilterOptions options;
  std::string source;
  const std::vector<std::string>* names = nullptr;
};

/// The loop for N sensors (fixed-size covariance for small N).
template <int N>
void runLoop(const ChainFilterData& d, const std::vector<double>& t, ChainResult& res) {
  const std::size_t S = d.w.size(), J = d.links.size();
  const std::size_t n = t.size();
  const Eigen::MatrixXd P0 = initialChainCovariance(d.options, S, d.root);
  ChainOrientationFilter<N> f(d.options, d.dt, d.links, d.gyr_noise, d.q0, P0);
  std::vector<LockMonitor> locks(J, LockMonitor(d.dt * static_cast<double>(d.stride)));
  std::vector<double> nis_sum(J, 0.0);
  std::size_t updates = 0;
  for (std::size_t i = 0; i < S; ++i) res.q_GS[i].resize(n);
  for (auto& je : res.joints) je.sigma_rel.resize(n);
  std::vector<Vec3> phi(S), dw(S), a(2 * J);
  const std::size_t h = d.stride;
  const double T = d.dt * static_cast<double>(h);
  for (std::size_t k = 0; k < n; ++k) {
    const auto c = static_cast<Eigen::Index>(k);
    if (k > 0) {
      for (std::size_t i = 0; i < S; ++i)
        phi[i] = stepRotation(d.w[i].col(c - 1), d.w[i].col(c), d.dt);
      f.predict(phi.data());
    }
    // Link updates at every stride-th sample (StreamFilter's rule).
    if (k % h == 0) {
      for (std::size_t i = 0; i < S; ++i) {
        const Eigen::Matrix3Xd& wi = d.w[i];
        dw[i] = streamAngularAcceleration(
            [&](std::size_t j) { return Vec3(wi.col(static_cast<Eigen::Index>(j))); }, k, n - 1, h,
            T);
      }
      for (std::size_t j = 0; j < J; ++j) {
        const std::size_t p = d.links[j].parent, ch = d.links[j].child;
        a[2 * j] =
            (*d.acc)[p].col(c) - d.b_parent[j] + leverTerm(d.w[p].col(c), dw[p], d.rParent(j));
        a[2 * j + 1] =
            (*d.acc)[ch].col(c) - d.b_child[j] + leverTerm(d.w[ch].col(c), dw[ch], d.rChild(j));
      }
      f.update(a.data());
      ++updates;
      for (std::size_t j = 0; j < J; ++j) {
        nis_sum[j] += f.lastNis(j);
        const std::size_t p = d.links[j].parent, ch = d.links[j].child;
        if (auto C =
                locks[j].push(f.lastNis(j), f.lastR(p) * a[2 * j], f.lastR(ch) * a[2 * j + 1])) {
          f.relock(j, *C);
          res.joints[j].relock_times.push_back(t[k]);
          logger().warn(
              "{}: the chain filter lost joint {}'s lock at t = {} s (innovations {:.0f} "
              "x the expected): re-locked {} and the segments below by {:.1f} deg from "
              "the link",
              d.source, res.joints[j].name, shortNumber(t[k]), locks[j].lastWindowNis() / 3.0,
              (*d.names)[ch], Eigen::AngleAxisd(*C).angle() / kRadPerDeg);
        }
      }
    }
    for (std::size_t i = 0; i < S; ++i) res.q_GS[i][k] = f.q(i);
    for (std::size_t j = 0; j < J; ++j) res.joints[j].sigma_rel[k] = f.relativeSigma(j);
  }
  for (std::size_t j = 0; j < J; ++j) {
    res.joints[j].filter_mean_nis = updates ? nis_sum[j] / static_cast<double>(updates) : 0.0;
  }
  res.filter_downweighted = f.downweighted();
}

/// Every joint's r refitted given the filter's orientations: with R_GSi
/// known the link (paper eq. 4-5) is linear in r,
///   [R_p K_p, -R_c K_c] [r_p; r_c] = R_c (y_c - b_c) - R_p (y_p - b_p),
/// three equations per sample where the joint-centre fit's norms give one
/// (the chain smoother's calibrate = "r", as a least-squares problem).
/// Huber-weighted (k = 3 link sigmas, as the smoother's robust loss; 5
/// reweightings), with the smoother's weak zero-mean prior on r and, for
/// near-hinge motion, the fit's value held along the unobservable direction.
/// K from the rates low-passed by the pair's rule (errors in variables:
/// noise in K shrinks r).
double refitJointCentres(ChainFilterData& d, const std::vector<Eigen::Matrix3Xd>& dgyr,
                         const ChainResult& res,
                         const SmootherOptions& so) {
  using Vec6 = Eigen::Matrix<double, 6, 1>;
  using Mat6 = Eigen::Matrix<double, 6, 6>;
  const std::size_t J = d.links.size();
  const auto n = static_cast<Eigen::Index>(res.q_GS.empty() ? 0 : res.q_GS[0].size());
  std::vector<double> change(J, 0.0);
  parallelFor(J, 0u, [&](std::size_t j) {
    const std::size_t p = d.links[j].parent, c = d.links[j].child;
    Vec6 x;
    x = d.r.segment<6>(6 * static_cast<Eigen::Index>(j));
    const Vec6 x_fit = x;
    const double sigma = d.links[j].link_sigma, k = 3.0;
    // Per sample the equations M x = y do not depend on x: formed once (M's
    // 18 entries column by column, then y), then reweighted.
    Eigen::Matrix<double, 21, Eigen::Dynamic> My(21, n);
    for (Eigen::Index t = 0; t < n; ++t) {
      const auto i = static_cast<std::size_t>(t);
      const Mat3 Rp = res.q_GS[p][i].toRotationMatrix(), Rc = res.q_GS[c][i].toRotationMatrix();
      Eigen::Map<Eigen::Matrix<double, 3, 6>> M(My.col(t).data());
      M.leftCols<3>() = Rp * leverMatrix(d.w[p].col(t), dgyr[p].col(t));
      M.rightCols<3>() = -Rc * leverMatrix(d.w[c].col(t), dgyr[c].col(t));
      My.col(t).tail<3>() =
          Rc * ((*d.acc)[c].col(t) - d.b_child[j]) - Rp * ((*d.acc)[p].col(t) - d.b_parent[j]);
    }
    for (int it = 0; it < 5; ++it) {
      Mat6 A = Mat6::Identity() / (so.r_prior_sigma * so.r_prior_sigma);
      Vec6 g = Vec6::Zero();
      const JointCenterResult& fit = res.joints[j].joint_center;
      if (fit.hinge) {
        const Vec6& u = fit.weakest_direction;
        const double w = 1.0 / (so.hinge_sigma * so.hinge_sigma);
        A += w * u * u.transpose();
        g += w * u * u.dot(x_fit);
      }
      for (Eigen::Index t = 0; t < n; ++t) {
        const Eigen::Map<const Eigen::Matrix<double, 3, 6>> M(My.col(t).data());
        const Vec3 y = My.col(t).tail<3>();
        const double e = (M * x - y).norm();
        const double w = e <= k * sigma ? 1.0 : k * sigma / e;
        A.noalias() += w * M.transpose() * M;
        g.noalias() += w * M.transpose() * y;
      }
      x = A.ldlt().solve(g);
    }
    change[j] = std::max((x.head<3>() - d.rParent(j)).norm(), (x.tail<3>() - d.rChild(j)).norm());
    d.r.segment<6>(6 * static_cast<Eigen::Index>(j)) = x;
  });
  return J ? *std::max_element(change.begin(), change.end()) : 0.0;
}

}  // namespace

ChainResult runChainFilter(const ChainTrial& trial, const ChainSpec& spec,
                           const ChainOptions& options, const ChainFilterStart* given) {
  checkChainOptions(options);
  const std::size_t S = trial.sensors(), J = spec.joints.size(), n = trial.size();
  StreamFilterOptions so = options.pipeline.streamOptions();
  so.calib_s = options.calib_s;
  so.static_s = options.static_s;
  // Per joint the joint-centre fit's calibration (or the chain smoother's,
  // `given`), not a two-sensor smoother's: the chain's is refined over the
  // whole chain (estimateChain) or by the r refits (filter_refits).
  so.smoother.calibrate = false;
  if (options.filter_max_update_hz > 0.0) so.max_update_hz = options.filter_max_update_hz;
  ChainResult res;
  res.method = "filter";
  res.joints.resize(J);
  res.q_GS.assign(S, {});
  res.gyr_noise.assign(S, 0.0);
  res.gyr_bias.assign(S, Vec3::Zero());
  const double dt = trial.dt();
  // The start-up's rows: the stream buffers until they span calib_s.
  std::size_t head = n;
  if (so.calib_s > 0.0) {
    for (std::size_t k = 0; k < n; ++k) {
      if (trial.t[k] - trial.t[0] >= so.calib_s) {
        head = k + 1;
        break;
      }
    }
  }
  // Fast trials start on the samples the link updates use (every m-th,
  // StreamFilterOptions::max_update_hz; ChainOptions::filter_decimated_start).
  const std::size_t start_every =
      options.filter_decimated_start && so.max_update_hz > 0.0
          ? std::max<std::size_t>(
                1, static_cast<std::size_t>(std::ceil(trial.rate_hz / so.max_update_hz - 1e-9)))
          : 1;
  auto t0 = Clock::now();
  std::vector<FilterStart> starts(J);
  forEachJointPair(trial, spec, options, "filter start-up", [&](std::size_t j, ImuTrial&& pair) {
    const ChainLink& l = spec.joints[j];
    if (head < n) pair = pair.slice(0, head);
    if (start_every > 1) pair = pair.everyNth(start_every);
    StreamFilterOptions sj = so;
    if (given) {
      // The chain smoother's calibration, held.
      const LinkCalibration& c = given->joints[j];
      sj.r1 = c.r1;
      sj.r2 = c.r2;
      sj.acc_bias1 = c.b1;
      sj.acc_bias2 = c.b2;
      sj.acc_bias_given = true;
    }
    try {
      starts[j] = startFilter(pair, sj, dt * static_cast<double>(start_every));
    } catch (const EstimationError& e) {
      throw EstimationError("joint " + ChainSpec::jointName(trial.names, l) + ": " + e.what());
    }
  });
  res.times.joint_center = since(t0);
  ChainFilterData d;
  d.dt = dt;
  d.stride = start_every * (starts.empty() ? 1 : starts[0].stride);
  d.acc = &trial.acc;
  d.root = spec.root;
  d.source = trial.source;
  d.names = &trial.names;
  d.options = starts.empty() ? so.filter : starts[0].filter;
  d.gyr_noise.assign(S, 0.0);
  d.q0.assign(S, Quat::Identity());
  d.r.resize(6 * static_cast<Eigen::Index>(J));
  std::vector<bool> seen(S, false);
  for (std::size_t j = 0; j < J; ++j) {
    const ChainLink& l = spec.joints[j];
    const FilterStart& st = starts[j];
    ChainJointEstimate& je = res.joints[j];
    je.name = ChainSpec::jointName(trial.names, l);
    je.link = l;
    if (st.cal.joint_center) je.joint_center = *st.cal.joint_center;
    je.heading = st.cal.heading;
    if (given) je.joint_center = given->joint_centers[j];
    je.calibration.r1 = st.cal.r1;
    je.calibration.r2 = st.cal.r2;
    je.calibration.b1 = st.cal.acc_bias1;
    je.calibration.b2 = st.cal.acc_bias2;
    je.link_sigma = st.cal.link_sigma;
    for (const auto& w : st.cal.warnings)
      logger().warn("{}: joint {}: {}", trial.source, je.name, w);
    d.links.push_back({l.parent, l.child, st.cal.link_sigma});
    d.r.segment<3>(6 * static_cast<Eigen::Index>(j)) = st.cal.r1;
    d.r.segment<3>(6 * static_cast<Eigen::Index>(j) + 3) = st.cal.r2;
    d.b_parent.push_back(st.cal.acc_bias1);
    d.b_child.push_back(st.cal.acc_bias2);
    // A sensor's gyro bias and noise from its first joint; the starting
    // orientations composed down the tree (the root's from its first joint).
    for (const bool parent : {true, false}) {
      const std::size_t i = parent ? l.parent : l.child;
      if (seen[i]) continue;
      seen[i] = true;
      res.gyr_bias[i] = parent ? st.cal.prep.gyr_bias1 : st.cal.prep.gyr_bias2;
      res.gyr_noise[i] = parent ? st.filter.gyr_noise1 : st.filter.gyr_noise2;
      d.q0[i] = parent ? st.q_GS1 : (d.q0[l.parent] * st.q_GS1.conjugate() * st.q_GS2).normalized();
    }
  }
  if (given) d.q0 = given->q0;
  d.gyr_noise = res.gyr_noise;
  d.w.resize(S);
  for (std::size_t i = 0; i < S; ++i) d.w[i] = trial.gyr[i].colwise() - res.gyr_bias[i];
  res.filter_calibration_samples = head;
  res.filter_update_hz = trial.rate_hz / static_cast<double>(d.stride);

  auto pass = [&]() {
    switch (S) {
      case 2:
        runLoop<2>(d, trial.t, res);
        break;
      case 3:
        runLoop<3>(d, trial.t, res);
        break;
      case 4:
        runLoop<4>(d, trial.t, res);
        break;
      case 5:
        runLoop<5>(d, trial.t, res);
        break;
      default:
        runLoop<Eigen::Dynamic>(d, trial.t, res);
        break;
    }
  };
  t0 = Clock::now();
  pass();
  // Offline: r refitted with the orientations, then the filter again.
  const int refits = options.calib_s > 0.0 || given ? 0 : options.filter_refits;
  if (refits > 0) {
    std::vector<Eigen::Matrix3Xd> dgyr(S);
    for (std::size_t j = 0; j < J; ++j) {
      const ChainLink& l = spec.joints[j];
      for (const bool parent : {true, false}) {
        const std::size_t i = parent ? l.parent : l.child;
        if (dgyr[i].cols() > 0) continue;
        const LowpassChoice& lp =
            parent ? starts[j].cal.prep.lowpass1 : starts[j].cal.prep.lowpass2;
        dgyr[i] = angularAcceleration(lowpassZeroPhase(d.w[i], lp.cutoff_hz, trial.rate_hz), dt);
      }
    }
    // A refit whose pass loses the lock more often than the one before is
    // undone, and the refits stop: on consumer-grade gait an r refitted with
    // poorly held orientations ran away and made the filter lose its lock
    // over and over (130 deg). (Undoing refits that raised the links' mean
    // NIS instead stopped good refits too: 7-min good-grade gait, hip 0.84
    // and 1.81 deg instead of 0.23 and 0.63.)
    auto relocks = [&]() {
      std::size_t count = 0;
      for (const auto& je : res.joints) count += je.relock_times.size();
      return count;
    };
    std::size_t best = relocks();
    Eigen::VectorXd best_r = d.r;
    Eigen::VectorXd x_prev, f_prev;
    for (int it = 0; it < refits; ++it) {
      const Eigen::VectorXd x = d.r;
      const double change = refitJointCentres(d, dgyr, res, options.pipeline.smoother);
      const Eigen::VectorXd f = d.r;
      res.filter_refits = it + 1;
      res.filter_refit_change_m = change;
      logger().info("{}: chain filter: r refitted ({}), largest change {:.2f} mm", trial.source,
                    it + 1, 1e3 * change);
      if (change < options.filter_refit_tolerance_m) break;
      // The refit r = F(r) contracts slowly (the filter's orientations take
      // up part of an r error): from the second refit on, Anderson
      // acceleration of depth 1 (Walker & Ni 2011, SIAM J. Numer. Anal. 49:
      // the mix of the last two refits that a secant says has no change
      // left), its step at most 10 refit changes long.
      Eigen::VectorXd next = f;
      if (it > 0) {
        const Eigen::VectorXd g = f - x, dg = g - (f_prev - x_prev);
        const double den = dg.squaredNorm();
        if (den > 0.0) {
          const Eigen::VectorXd step = -(g.dot(dg) / den) * (f - f_prev);
          if (step.norm() <= 10.0 * g.norm()) next = f + step;
        }
      }
      x_prev = x;
      f_prev = f;
      d.r = next;
      for (auto& je : res.joints) je.relock_times.clear();
      pass();
      const std::size_t now = relocks();
      if (now > best) {
        logger().warn(
            "{}: chain filter: with the refitted r the filter lost its lock {} times "
            "(before: {}); the refit is undone",
            trial.source, now, best);
        res.filter_refit_undone = true;
        d.r = best_r;
        for (auto& je : res.joints) je.relock_times.clear();
        pass();
        break;
      }
      best = now;
      best_r = next;
    }
    for (std::size_t j = 0; j < J; ++j) {
      res.joints[j].calibration.r1 = d.rParent(j);
      res.joints[j].calibration.r2 = d.rChild(j);
    }
  }
  res.times.solve = since(t0);
  for (const auto& q : res.q_GS) {
    for (const auto& x : q) {
      if (!x.coeffs().allFinite()) throw EstimationError("the chain filter diverged (NaN)");
    }
  }
  for (ChainJointEstimate& je : res.joints) {
    const auto& qp = res.q_GS[je.link.parent];
    const auto& qc = res.q_GS[je.link.child];
    je.q_rel.resize(n);
    for (std::size_t k = 0; k < n; ++k) je.q_rel[k] = qp[k].conjugate() * qc[k];
  }
  return res;
}

}  // namespace jointkin
