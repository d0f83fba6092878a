// jointkin: the chain filter's run over a trial (chain_estimator.hpp).
#include <Eigen/Cholesky>
#include <algorithm>
#include <stdexcept>
#include <chrono>
#include <deque>
#include <memory>
#include <cmath>

#include "jointkin/chain/chain_estimator.hpp"
#include "jointkin/error.hpp"
#include "jointkin/estimation/chain_filter.hpp"
#include "jointkin/estimation/stream_filter.hpp"
#include "jointkin/io/chain_csv.hpp"
#include "jointkin/io/text_file.hpp"
#include "jointkin/log.hpp"
#include "jointkin/model/integrate.hpp"
#include "jointkin/model/joint_center_accel.hpp"
#include "jointkin/model/preprocess.hpp"
#include "jointkin/parallel.hpp"
#include "jointkin/profile.hpp"

namespace jointkin {

void checkChainLinks(const ChainResult& res, const std::string& who, double span_s) {
  for (const ChainJointEstimate& je : res.joints) {
    const std::string w = checkLinkConsistency(je.filter_median_nis, "joint " + je.name + ": " + who, false,
                                               je.relock_times.size(), span_s);
    if (!w.empty()) logger().warn("{}", w);
  }
}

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

/// The chain filter's per-sample step for N sensors (fixed-size covariance
/// for small N): the whole trial's loop (runLoop) and the stream
/// (ChainStreamFilter) run the same code.
template <int N>
class ChainFilterPass {
 public:
  ChainFilterPass(const ChainFilterData& d, ChainResult& res)
      : d_(d),
        res_(res),
        f_(d.options, d.dt, d.links, d.gyr_noise, d.q0,
           initialChainCovariance(d.options, d.q0.size(), d.root)),
        locks_(d.links.size(), LockMonitor(d.dt * static_cast<double>(d.stride), lockOptions(d.options))),
        nis_sum_(d.links.size(), 0.0),
        nis_median_(d.links.size()),
        phi_(d.q0.size()),
        dw_(d.q0.size()),
        a_(2 * d.links.size()) {}

  /// Sample k at time t: w(i, j) is sensor i's bias-corrected rate at
  /// sample j (asked for j in [k - 2h, k + 2h], up to `last`, the last
  /// sample known), acc(i) its specific force at k.
  template <typename Rates, typename Acc>
  void step(std::size_t k, std::size_t last, double t, const Rates& w, const Acc& acc) {
    const std::size_t S = phi_.size(), J = d_.links.size();
    if (k > 0) {
      for (std::size_t i = 0; i < S; ++i) phi_[i] = stepRotation(w(i, k - 1), w(i, k), d_.dt);
      f_.predict(phi_.data());
    }
    // Link updates at every stride-th sample (StreamFilter's rule).
    const std::size_t h = d_.stride;
    if (k % h != 0) return;
    const double T = d_.dt * static_cast<double>(h);
    for (std::size_t i = 0; i < S; ++i) {
      dw_[i] = streamAngularAcceleration([&](std::size_t j) { return Vec3(w(i, j)); }, k, last, h, T);
    }
    for (std::size_t j = 0; j < J; ++j) {
      const std::size_t p = d_.links[j].parent, ch = d_.links[j].child;
      a_[2 * j] = acc(p) - d_.b_parent[j] + leverTerm(w(p, k), dw_[p], d_.rParent(j));
      a_[2 * j + 1] = acc(ch) - d_.b_child[j] + leverTerm(w(ch, k), dw_[ch], d_.rChild(j));
    }
    f_.update(a_.data());
    ++updates_;
    for (std::size_t j = 0; j < J; ++j) {
      nis_sum_[j] += f_.lastNis(j);
      nis_median_[j].add(f_.lastNis(j));
      const std::size_t p = d_.links[j].parent, ch = d_.links[j].child;
      if (auto C = locks_[j].push(f_.lastNis(j), f_.lastR(p) * a_[2 * j], f_.lastR(ch) * a_[2 * j + 1])) {
        f_.relock(j, *C);
        res_.joints[j].relock_times.push_back(t);
        logger().warn(
            "{}: the chain filter lost joint {}'s lock at t = {} s (innovations {:.0f} "
            "x the expected): re-locked {} and the segments below by {:.1f} deg from "
            "the link",
            d_.source, res_.joints[j].name, shortNumber(t), locks_[j].lastWindowNis() / 3.0,
            (*d_.names)[ch], Eigen::AngleAxisd(*C).angle() / kRadPerDeg);
      }
    }
  }
  const ChainOrientationFilter<N>& filter() const { return f_; }
  /// The run's statistics into the result.
  void finish() {
    for (std::size_t j = 0; j < d_.links.size(); ++j) {
      res_.joints[j].filter_mean_nis = updates_ ? nis_sum_[j] / static_cast<double>(updates_) : 0.0;
      res_.joints[j].filter_median_nis = nis_median_[j].median();
    }
    res_.filter_downweighted = f_.downweighted();
  }

 private:
  const ChainFilterData& d_;
  ChainResult& res_;
  ChainOrientationFilter<N> f_;
  std::vector<LockMonitor> locks_;
  std::vector<double> nis_sum_;
  std::vector<NisMedian> nis_median_;
  std::size_t updates_ = 0;
  std::vector<Vec3> phi_, dw_, a_;
};

/// The whole trial's loop for N sensors.
template <int N>
void runLoop(const ChainFilterData& d, const std::vector<double>& t, ChainResult& res) {
  const std::size_t S = d.w.size(), J = d.links.size();
  const std::size_t n = t.size();
  ChainFilterPass<N> pass(d, res);
  for (std::size_t i = 0; i < S; ++i) res.q_GS[i].resize(n);
  for (auto& je : res.joints) je.sigma_rel.resize(n);
  for (std::size_t k = 0; k < n; ++k) {
    const auto c = static_cast<Eigen::Index>(k);
    pass.step(
        k, n - 1, t[k], [&](std::size_t i, std::size_t j) { return d.w[i].col(static_cast<Eigen::Index>(j)); },
        [&](std::size_t i) { return (*d.acc)[i].col(c); });
    for (std::size_t i = 0; i < S; ++i) res.q_GS[i][k] = pass.filter().q(i);
    for (std::size_t j = 0; j < J; ++j) res.joints[j].sigma_rel[k] = pass.filter().relativeSigma(j);
  }
  pass.finish();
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

/// The two-sensor stream's options for a chain's per-joint start-up.
StreamFilterOptions chainStreamOptions(const ChainOptions& options) {
  StreamFilterOptions so = options.pipeline.streamOptions();
  so.calib_s = options.calib_s;
  so.static_s = options.static_s;
  // Per joint the joint-centre fit's calibration (or the chain smoother's,
  // `given`), not a two-sensor smoother's: the chain's is refined over the
  // whole chain (estimateChain) or by the r refits (filter_refits).
  so.smoother.calibrate = false;
  if (options.filter_max_update_hz > 0.0) so.max_update_hz = options.filter_max_update_hz;
  return so;
}

/// A chain filter's result before its pass: S sensors, J joints.
ChainResult emptyFilterResult(std::size_t S, std::size_t J) {
  ChainResult res;
  res.method = "filter";
  res.joints.resize(J);
  res.q_GS.assign(S, {});
  res.gyr_noise.assign(S, 0.0);
  res.gyr_bias.assign(S, Vec3::Zero());
  res.gyr_bias_sigma.assign(S, 0.0);
  return res;
}

/// Every joint's start-up on the trial's first `head` rows (the joints in
/// parallel), the starting orientations composed down the tree: the
/// filter's data without the rates and forces (w, acc), and in `res` the
/// joints' calibrations and the sensors' gyro biases and noise.
ChainFilterData startChainFilter(const ChainTrial& trial, std::size_t head, const ChainSpec& spec,
                                 const ChainOptions& options, const StreamFilterOptions& so,
                                 const ChainFilterStart* given, ChainResult& res,
                                 std::vector<FilterStart>& starts) {
  const std::size_t S = trial.sensors(), J = spec.joints.size(), n = trial.size();
  const double dt = trial.dt();
  // Fast trials start on the samples the link updates use (every m-th,
  // StreamFilterOptions::max_update_hz; ChainOptions::filter_decimated_start).
  const std::size_t start_every =
      options.filter_decimated_start && so.max_update_hz > 0.0
          ? std::max<std::size_t>(
                1, static_cast<std::size_t>(std::ceil(trial.rate_hz / so.max_update_hz - 1e-9)))
          : 1;
  auto t0 = Clock::now();
  starts.assign(J, FilterStart());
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
    // The Jacobian's vectors unfiltered (FilterLink::jacobian_lowpass_hz 0):
    // low-passed as for two sensors (jacobianLowpass: on gait the hip's link
    // only) the chain's knee got worse (20 seeds, p90: gait good 0.39 ->
    // 0.45 deg, consumer 1.46 -> 1.65, jogging consumer 1.16 -> 1.35; chair
    // rises good max 1.04 -> 0.66).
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
      res.gyr_bias_sigma[i] = parent ? st.cal.prep.gyr_bias_sigma1 : st.cal.prep.gyr_bias_sigma2;
      res.gyr_noise[i] = parent ? st.filter.gyr_noise1 : st.filter.gyr_noise2;
      d.q0[i] = parent ? st.q_GS1 : (d.q0[l.parent] * st.q_GS1.conjugate() * st.q_GS2).normalized();
    }
  }
  if (given) d.q0 = given->q0;
  // The other sensors' initial sigma: the chain smoother's start has its own
  // (FilterOptions::init_sigma_smoothed); the joints' starts carry theirs.
  if (given) d.options.init_sigma2 = so.filter.initSigmaOthers(true);
  res.filter_init_sigma = d.options.init_sigma2;
  d.gyr_noise = res.gyr_noise;
  res.filter_calibration_samples = head;
  res.filter_update_hz = trial.rate_hz / static_cast<double>(d.stride);
  return d;
}

}  // namespace

ChainResult runChainFilter(const ChainTrial& trial, const ChainSpec& spec,
                           const ChainOptions& options, const ChainFilterStart* given) {
  checkChainOptions(options);
  const std::size_t S = trial.sensors(), J = spec.joints.size(), n = trial.size();
  const StreamFilterOptions so = chainStreamOptions(options);
  ChainResult res = emptyFilterResult(S, J);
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
  std::vector<FilterStart> starts;
  ChainFilterData d = startChainFilter(trial, head, spec, options, so, given, res, starts);
  d.acc = &trial.acc;
  d.w.resize(S);
  for (std::size_t i = 0; i < S; ++i) d.w[i] = trial.gyr[i].colwise() - res.gyr_bias[i];
  auto pass = [&]() {
    const StageTimer timer("chain filter pass");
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
  const auto t0 = Clock::now();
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
  // As the two-sensor filter's (a gyro read in deg/s: exit 0 before).
  checkChainLinks(res, "the chain filter", trial.duration());
  return res;
}

namespace {

/// The stream's pass for any N: ChainFilterPass<N> over the rows kept.
struct StreamRows {
  std::deque<std::vector<Vec3>> w, acc;  // per row: per sensor
  std::size_t first = 0;                 // sample index of the front row
  const Vec3& rate(std::size_t i, std::size_t k) const { return w[k - first][i]; }
  const Vec3& force(std::size_t i, std::size_t k) const { return acc[k - first][i]; }
};

struct StreamPassBase {
  virtual ~StreamPassBase() = default;
  virtual void step(std::size_t k, std::size_t last, double t, const StreamRows& rows) = 0;
  virtual Quat q(std::size_t i) const = 0;
  virtual Vec3 sigma(std::size_t j) const = 0;
  virtual void finish() = 0;
};

template <int N>
struct StreamPass final : StreamPassBase {
  StreamPass(const ChainFilterData& d, ChainResult& res) : pass(d, res) {}
  void step(std::size_t k, std::size_t last, double t, const StreamRows& rows) override {
    pass.step(
        k, last, t, [&](std::size_t i, std::size_t j) { return rows.rate(i, j); },
        [&](std::size_t i) { return rows.force(i, k); });
  }
  Quat q(std::size_t i) const override { return pass.filter().q(i); }
  Vec3 sigma(std::size_t j) const override { return pass.filter().relativeSigma(j); }
  void finish() override { pass.finish(); }
  ChainFilterPass<N> pass;
};

std::unique_ptr<StreamPassBase> makeStreamPass(const ChainFilterData& d, ChainResult& res) {
  switch (d.q0.size()) {
    case 2: return std::make_unique<StreamPass<2>>(d, res);
    case 3: return std::make_unique<StreamPass<3>>(d, res);
    case 4: return std::make_unique<StreamPass<4>>(d, res);
    case 5: return std::make_unique<StreamPass<5>>(d, res);
    default: return std::make_unique<StreamPass<Eigen::Dynamic>>(d, res);
  }
}

}  // namespace

struct ChainStreamFilter::Impl {
  ChainSpec spec;
  ChainOptions options;
  StreamFilterOptions so;
  ChainTrial head;  // the start-up's rows (names, t, acc, gyr)
  std::vector<long> head_lines;
  std::vector<std::vector<Vec3>> head_acc, head_gyr;  // per sensor
  ChainResult res;
  ChainFilterData d;
  std::unique_ptr<StreamPassBase> pass;
  StreamRows rows;
  std::size_t n_in = 0, next = 0;  // rows pushed; the next sample to filter
  double t_prev = 0.0, dt = 0.0;
  long line_prev = 0;
  std::deque<double> t;  // times of the rows not yet filtered (from `next` on)
  bool finished = false;  // finish() was called: push() and finish() throw

  void start() {
    const std::size_t S = head.names.size(), n = head_lines.size();
    TrialReadOptions read;
    read.time_tolerance = so.time_tolerance;
    head = chainTrialFromSamples(head.source, head.names, head.t, std::move(head_acc),
                                 std::move(head_gyr), head_lines, read);
    dt = head.dt();
    std::vector<FilterStart> starts;
    d = startChainFilter(head, n, spec, options, so, nullptr, res, starts);
    pass = makeStreamPass(d, res);
    for (std::size_t k = 0; k < n; ++k) {
      const auto c = static_cast<Eigen::Index>(k);
      std::vector<Vec3> w(S), a(S);
      for (std::size_t i = 0; i < S; ++i) {
        w[i] = head.gyr[i].col(c) - res.gyr_bias[i];
        a[i] = head.acc[i].col(c);
      }
      rows.w.push_back(std::move(w));
      rows.acc.push_back(std::move(a));
    }
    t.assign(head.t.begin(), head.t.end());
  }

  /// Filters every sample whose neighbours (2 link steps ahead) are known,
  /// or all that are left at the end.
  void run(bool at_end, std::vector<ChainStreamRow>& out) {
    const std::size_t last = n_in - 1, reach = 2 * d.stride;
    while (next < n_in && (at_end || next + reach <= last)) {
      pass->step(next, last, t.front(), rows);
      ChainStreamRow r;
      r.t = t.front();
      bool finite = true;
      for (std::size_t i = 0; i < head.names.size(); ++i) {
        r.q_GS.push_back(pass->q(i));
        finite = finite && r.q_GS.back().coeffs().allFinite();
      }
      for (std::size_t j = 0; j < spec.joints.size(); ++j) {
        const ChainLink& l = spec.joints[j];
        r.q_rel.push_back(r.q_GS[l.parent].conjugate() * r.q_GS[l.child]);
        r.sigma_rad.push_back(pass->sigma(j));
        finite = finite && r.sigma_rad.back().allFinite();
      }
      if (!finite) {
        throw EstimationError("the chain filter diverged (NaN) at t = " + shortNumber(r.t) +
                              " s; the stream ends here");
      }
      out.push_back(std::move(r));
      ++next;
      // Keep the rows the next sample's differences reach back to.
      while (rows.first + reach + 1 < next) {
        rows.w.pop_front();
        rows.acc.pop_front();
        ++rows.first;
      }
      t.pop_front();
    }
    if (at_end) pass->finish();
  }
};

ChainStreamFilter::ChainStreamFilter(std::vector<std::string> names, ChainSpec spec,
                                     ChainOptions options, std::string source)
    : impl_(std::make_unique<Impl>()) {
  checkChainOptions(options);
  if (options.calib_s <= 0.0) {
    throw InputError("calib_s", 0, 0, "the chain filter's stream needs a calibration window (calib_s > 0)");
  }
  Impl& m = *impl_;
  m.spec = std::move(spec);
  m.options = std::move(options);
  m.so = chainStreamOptions(m.options);
  m.head.source = std::move(source);
  m.head.names = std::move(names);
  m.head_acc.resize(m.head.names.size());
  m.head_gyr.resize(m.head.names.size());
  m.res = emptyFilterResult(m.head.names.size(), m.spec.joints.size());
}

ChainStreamFilter::~ChainStreamFilter() = default;

bool ChainStreamFilter::started() const { return impl_->pass != nullptr; }

const ChainResult& ChainStreamFilter::result() const { return impl_->res; }

void ChainStreamFilter::push(double t, const std::vector<Vec3>& acc, const std::vector<Vec3>& gyr,
                             long line, std::vector<ChainStreamRow>& out) {
  Impl& m = *impl_;
  if (m.finished) throw std::logic_error("push() after finish(): the stream is closed (start a new filter)");
  const std::size_t S = m.head.names.size();
  if (acc.size() != S || gyr.size() != S) {
    throw InputError(m.head.source, line, 0, "a row with " + std::to_string(acc.size()) +
                                                 " sensors for a stream of " + std::to_string(S));
  }
  if (m.n_in > 0 && !(t > m.t_prev)) {
    throw InputError(m.head.source, line, 1,
                     "time is not strictly increasing: t = " + shortNumber(t) + " s after t = " +
                         shortNumber(m.t_prev) + " s (line " + std::to_string(m.line_prev) + ")");
  }
  if (m.pass) {
    const double step = t - m.t_prev;
    if (std::abs(step - m.dt) > m.so.time_tolerance * m.dt) {
      throw InputError(m.head.source, line, 1,
                       (step > m.dt ? "gap in time of " : "irregular sampling: time step ") +
                           shortNumber(step) + " s against the stream's " + shortNumber(m.dt) +
                           " s after t = " + shortNumber(m.t_prev) + " s (line " +
                           std::to_string(m.line_prev) + ")");
    }
  }
  m.t_prev = t;
  m.line_prev = line;
  ++m.n_in;
  if (!m.pass) {
    m.head.t.push_back(t);
    m.head_lines.push_back(line);
    for (std::size_t i = 0; i < S; ++i) {
      m.head_acc[i].push_back(acc[i]);
      m.head_gyr[i].push_back(gyr[i]);
    }
    // runChainFilter's head: the rows up to the first calib_s after the first.
    if (t - m.head.t.front() < m.options.calib_s) return;
    m.start();
  } else {
    std::vector<Vec3> w(S);
    for (std::size_t i = 0; i < S; ++i) w[i] = gyr[i] - m.res.gyr_bias[i];
    m.rows.w.push_back(std::move(w));
    m.rows.acc.push_back(acc);
    m.t.push_back(t);
  }
  m.run(false, out);
}

void ChainStreamFilter::finish(std::vector<ChainStreamRow>& out) {
  Impl& m = *impl_;
  if (m.finished) throw std::logic_error("finish() called twice: the stream is closed (start a new filter)");
  m.finished = true;
  if (!m.pass) {
    throw EstimationError("the stream ended after " + std::to_string(m.n_in) +
                          " rows, before the chain filter's calibration window of " +
                          shortNumber(m.options.calib_s) + " s was full");
  }
  m.run(true, out);
  checkChainLinks(m.res, "the chain filter", m.head.t.empty() ? 0.0 : m.t_prev - m.head.t.front());
}

}  // namespace jointkin
