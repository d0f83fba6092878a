#include "jointkin/estimation/heading_observability.hpp"

#include <algorithm>
#include <cmath>
#include <optional>

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <fmt/format.h>

#include "jointkin/error.hpp"
#include "jointkin/model/joint_center_accel.hpp"
#include "jointkin/model/sampling.hpp"
#include "jointkin/profile.hpp"

namespace jointkin {

namespace {

using Mat312 = Eigen::Matrix<double, 3, 12>;
using Mat12 = Eigen::Matrix<double, 12, 12>;
using Vec12 = Eigen::Matrix<double, 12, 1>;

std::size_t strideFor(std::size_t n) {
  return std::max<std::size_t>(1, (n + kHeadingSigmaMaxSamples - 1) / kHeadingSigmaMaxSamples);
}

/// Per profile sample, in G: u_i = R_i a_jc,i and the derivatives of u_i
/// by r_i (R_i K_i) and by b_i (-R_i).
struct Row {
  Vec3 u1, u2;
  Vec3 v = Vec3::UnitZ();  ///< the vertical (gravity's direction in G) there
  Mat3 P1, P2, R1, R2;
  double w = 1.0;
};

/// One point of the profile: the total cost and each block's share.
struct ProfilePoint {
  double total = 0.0;
  std::vector<double> block;
};

/// A turn by delta about the unit axis v (Rodrigues).
Mat3 turnAbout(const Vec3& v, double c, double s) {
  return c * Mat3::Identity() + s * skew(v) + (1.0 - c) * v * v.transpose();
}

/// The profile at delta. Each block of block_len rows also gets a free
/// horizontal offset (its rows' horizontal residuals less their weighted
/// mean): the estimate's orientations follow the gyros only up to their
/// noise, and that freedom tilts each sensor by the milliradians that move
/// a share of gravity (10 mrad: 0.1 m/s^2) into the horizontal, fitted to
/// the other sensor's noise at the estimate's own heading. A re-solve at
/// another heading would fit those tilts anew; holding them would make the
/// estimate's heading look determined where nothing determines it (an
/// ergometer's hip: 12-30 deg "sigma" against 20-166 deg errors). The
/// offsets take a tilt per block at every delta, at the cost of the
/// horizontal acceleration's mean over each block.
ProfilePoint evaluate(const std::vector<Row>& rows, double delta,
                      const Eigen::Matrix<double, 12, 1>& prior, std::size_t block_len,
                      std::size_t blocks) {
  const double cd = std::cos(delta), sd = std::sin(delta);
  const auto blockEnd = [&](std::size_t b) {
    return b + 1 == blocks ? rows.size() : (b + 1) * block_len;
  };
  Mat12 M = prior.asDiagonal();
  Vec12 g = Vec12::Zero();
  std::vector<Mat312> Bs;
  std::vector<Vec3> cs;
  for (std::size_t b = 0; b < blocks; ++b) {
    const std::size_t k0 = b * block_len, k1 = blockEnd(b);
    Bs.resize(k1 - k0);
    cs.resize(k1 - k0);
    Mat312 mB = Mat312::Zero();
    Vec3 mc = Vec3::Zero();
    double ws = 0.0;
    for (std::size_t k = k0; k < k1; ++k) {
      const Row& r = rows[k];
      const Mat3 Rv = turnAbout(r.v, cd, sd);
      Mat312& B = Bs[k - k0];
      B.block<3, 3>(0, 0) = r.P1;
      B.block<3, 3>(0, 3) = -Rv * r.P2;
      B.block<3, 3>(0, 6) = -r.R1;
      B.block<3, 3>(0, 9) = Rv * r.R2;
      cs[k - k0] = r.u1 - Rv * r.u2;
      const Mat3 H = Mat3::Identity() - r.v * r.v.transpose();
      mB.noalias() += r.w * H * B;
      mc.noalias() += r.w * H * cs[k - k0];
      ws += r.w;
    }
    mB /= ws;
    mc /= ws;
    for (std::size_t k = k0; k < k1; ++k) {
      const Mat312 B = Bs[k - k0] - mB;
      const Vec3 c = cs[k - k0] - mc;
      M.noalias() += rows[k].w * B.transpose() * B;
      g.noalias() += rows[k].w * B.transpose() * c;
    }
  }
  const Vec12 d = -M.ldlt().solve(g);
  ProfilePoint p;
  p.block.assign(blocks, 0.0);
  const Vec3 dr1 = d.segment<3>(0), dr2 = d.segment<3>(3), db1 = d.segment<3>(6),
             db2 = d.segment<3>(9);
  for (std::size_t b = 0; b < blocks; ++b) {
    const std::size_t k0 = b * block_len, k1 = blockEnd(b);
    Vec3 m = Vec3::Zero();
    double ws = 0.0, e2 = 0.0;
    for (std::size_t k = k0; k < k1; ++k) {
      const Row& r = rows[k];
      const Mat3 Rv = turnAbout(r.v, cd, sd);
      const Vec3 e = (r.u1 + r.P1 * dr1 - r.R1 * db1) - Rv * (r.u2 + r.P2 * dr2 - r.R2 * db2);
      m.noalias() += r.w * (e - r.v * r.v.dot(e));
      ws += r.w;
      e2 += r.w * e.squaredNorm();
    }
    m /= ws;
    // sum w |e - m_h|^2 = sum w |e|^2 - ws |m|^2 (m horizontal, the weighted mean).
    p.block[b] = e2 - ws * m.squaredNorm();
  }
  for (double x : p.block) p.total += x;
  p.total += d.dot(prior.asDiagonal() * d);
  return p;
}

}  // namespace

namespace {

/// Every stride-th of n samples: the specific force and K (kOf(sensor, k)).
template <class KOf>
HeadingSamples strided(const Eigen::Matrix3Xd& y1, const Eigen::Matrix3Xd& y2, std::size_t n,
                       double dt, const KOf& kOf) {
  HeadingSamples s;
  s.dt = dt;
  s.stride = strideFor(n);
  const std::size_t m = n == 0 ? 0 : (n - 1) / s.stride + 1;
  s.index.resize(m);
  s.K1.resize(m);
  s.K2.resize(m);
  for (auto* near : {&s.near1, &s.near2}) {
    for (auto& x : *near) x.resize(3, static_cast<Eigen::Index>(m));
  }
  for (std::size_t j = 0; j < m; ++j) {
    const std::size_t k = j * s.stride;
    const auto cj = static_cast<Eigen::Index>(j);
    s.index[j] = k;
    s.K1[j] = kOf(1, k);
    s.K2[j] = kOf(2, k);
    for (int o = -kLagWindow; o <= kLagWindow; ++o) {
      const auto kk = static_cast<Eigen::Index>(
          std::clamp<long>(static_cast<long>(k) + o, 0, static_cast<long>(n) - 1));
      s.near1[static_cast<std::size_t>(o + kLagWindow)].col(cj) = y1.col(kk);
      s.near2[static_cast<std::size_t>(o + kLagWindow)].col(cj) = y2.col(kk);
    }
  }
  return s;
}

}  // namespace

HeadingSamples headingSamples(const Eigen::Matrix3Xd& y1, const Eigen::Matrix3Xd& gyr1,
                              const Eigen::Matrix3Xd& dgyr1, const Eigen::Matrix3Xd& y2,
                              const Eigen::Matrix3Xd& gyr2, const Eigen::Matrix3Xd& dgyr2,
                              double dt) {
  return strided(y1, y2, static_cast<std::size_t>(y1.cols()), dt, [&](int i, std::size_t k) {
    const auto c = static_cast<Eigen::Index>(k);
    return i == 1 ? leverMatrix(gyr1.col(c), dgyr1.col(c)) : leverMatrix(gyr2.col(c), dgyr2.col(c));
  });
}

namespace {

/// The rows of a joint's profile at the estimate, their verticals and
/// robust weights, the re-fit's prior and the blocks.
struct LinkProfile {
  std::vector<Row> rows;
  Vec12 prior;
  std::size_t block_len = 1, blocks = 0;
};

/// The lag profile reads shifted specific force through a band-limited
/// kernel (model/sampling.hpp shiftKernel, cutoff 0.3 cycles per sample):
/// its magnitude response is the same for every shift, so the noise it
/// passes is too. Between two samples linear interpolation averages the
/// noise away (its variance (1 - u)^2 + u^2 of a sample's), and the cost
/// dropped towards half-sample shifts (0 / 12 ms found as 1.1 / 12.3 and
/// then swinging +-0.6 ms between rounds; simulate gait --vary --seed 3
/// --acc-lag 0,12).
constexpr double kLagProfileCutoff = 0.3;

/// Sensor i's specific force of row j read by kernel k (shiftKernel).
Vec3 shiftedForce(const HeadingSamples& s, int sensor, std::size_t j, const ShiftKernel& k) {
  const auto& near = sensor == 1 ? s.near1 : s.near2;
  const auto c = static_cast<Eigen::Index>(j);
  return k.apply([&](int o) { return near[static_cast<std::size_t>(o + kLagWindow)].col(c); });
}

std::optional<LinkProfile> buildProfile(const HeadingSamples& s, const std::vector<Quat>& q1,
                                        const std::vector<Quat>& q2, const LinkCalibration& c) {
  LinkProfile lp;
  const std::size_t m = s.index.size();
  if (m == 0 || s.dt <= 0.0) return std::nullopt;
  const std::size_t block_len = std::max<std::size_t>(
      1, static_cast<std::size_t>(std::lround(kHeadingSigmaBlockS / (s.dt * s.stride))));
  const std::size_t blocks = m / block_len;
  if (blocks < 4) return std::nullopt;
  std::vector<Row>& rows = lp.rows;
  rows.reserve(m);
  Vec3 up = Vec3::Zero();
  for (std::size_t j = 0; j < m; ++j) {
    const std::size_t k = s.index[j];
    if (k >= q1.size() || k >= q2.size()) break;
    const auto cj = static_cast<Eigen::Index>(j);
    Row r;
    r.R1 = q1[k].toRotationMatrix();
    r.R2 = q2[k].toRotationMatrix();
    r.u1 = r.R1 * (s.near1[kLagWindow].col(cj) - c.b1 + s.K1[j] * c.r1);
    r.u2 = r.R2 * (s.near2[kLagWindow].col(cj) - c.b2 + s.K2[j] * c.r2);
    r.P1 = r.R1 * s.K1[j];
    r.P2 = r.R2 * s.K2[j];
    if (!r.u1.allFinite() || !r.u2.allFinite()) return std::nullopt;
    up += r.u1 + r.u2;
    rows.push_back(r);
  }
  if (rows.empty() || rows.size() < blocks * block_len) return std::nullopt;
  if (!(up.norm() > 0.0)) return std::nullopt;
  // The vertical: gravity's direction in G, which the estimate's common
  // frame may turn slowly (the gyro-bias corrections): the mean of both
  // sensors' joint-centre specific force over kHeadingVerticalS around
  // each sample. (Against one vertical for the trial, the gravity that a
  // drifting common tilt leaks into the horizontal matched on both sides
  // and made an ergometer's hip look determined to 0.3 deg.)
  {
    const std::size_t half = std::max<std::size_t>(
        1, static_cast<std::size_t>(std::lround(0.5 * kHeadingVerticalS / (s.dt * s.stride))));
    std::vector<Vec3> prefix(rows.size() + 1, Vec3::Zero());
    for (std::size_t k = 0; k < rows.size(); ++k) prefix[k + 1] = prefix[k] + rows[k].u1 + rows[k].u2;
    for (std::size_t k = 0; k < rows.size(); ++k) {
      const std::size_t a = k > half ? k - half : 0, b = std::min(rows.size(), k + half + 1);
      const Vec3 m = prefix[b] - prefix[a];
      rows[k].v = m.norm() > 0.0 ? Vec3(m.normalized()) : Vec3(up.normalized());
    }
  }
  // Robust weights at the estimate (Huber at 3 x the median residual): a
  // spike or a saturated span must not make the profile.
  std::vector<double> mag(rows.size());
  for (std::size_t k = 0; k < rows.size(); ++k) mag[k] = (rows[k].u1 - rows[k].u2).norm();
  std::vector<double> sorted = mag;
  std::nth_element(sorted.begin(), sorted.begin() + static_cast<long>(sorted.size() / 2),
                   sorted.end());
  const double tau = 3.0 * sorted[sorted.size() / 2];
  double var = 0.0, wsum = 0.0;
  for (std::size_t k = 0; k < rows.size(); ++k) {
    rows[k].w = (tau > 0.0 && mag[k] > tau) ? tau / mag[k] : 1.0;
    var += rows[k].w * mag[k] * mag[k];
    wsum += rows[k].w;
  }
  // A weak prior on the re-fit (r 0.1 m, b 0.5 m/s^2 per axis, in units of
  // the residual's variance per axis): it only holds what the data leave
  // free (a hinge's axis direction of r).
  const double s2 = std::max(var / (3.0 * std::max(wsum, 1.0)), 1e-12);
  Vec12& prior = lp.prior;
  prior << Vec3::Constant(s2 / (0.1 * 0.1)), Vec3::Constant(s2 / (0.1 * 0.1)),
      Vec3::Constant(s2 / (0.5 * 0.5)), Vec3::Constant(s2 / (0.5 * 0.5));
  lp.block_len = block_len;
  lp.blocks = blocks;
  return lp;
}

}  // namespace

HeadingObservability headingObservability(const HeadingSamples& s, const std::vector<Quat>& q1,
                                          const std::vector<Quat>& q2, const LinkCalibration& c) {
  const StageTimer timer("heading observability");
  HeadingObservability h;
  std::optional<LinkProfile> lp = buildProfile(s, q1, q2, c);
  if (!lp) return h;
  const std::vector<Row>& rows = lp->rows;
  const Vec12& prior = lp->prior;
  const std::size_t block_len = lp->block_len, blocks = lp->blocks;
  h.samples = rows.size();
  h.blocks = blocks;
  const double B = static_cast<double>(blocks);
  // The spread of a per-block quantity's sum (batch means).
  const auto sumSd = [&](const std::vector<double>& x) {
    double mean = 0.0;
    for (double v : x) mean += v;
    mean /= B;
    double ss = 0.0;
    for (double v : x) ss += (v - mean) * (v - mean);
    return std::sqrt(ss * B / (B - 1.0));
  };
  const ProfilePoint p0 = evaluate(rows, 0.0, prior, block_len, blocks);
  // Every other heading on a grid kept 22.5 deg from the estimate's: how
  // many times its own spread the cost rises there (z). Where some heading
  // fits about as well (z small) the data leave the heading open, however
  // sharp the profile looks at the estimate.
  constexpr int kGrid = 8;
  h.profile_min_ratio = std::numeric_limits<double>::infinity();
  h.profile_min_z = std::numeric_limits<double>::infinity();
  std::vector<double> dj(blocks);
  for (int i = 0; i < kGrid; ++i) {
    const double d = 2.0 * kPi * (i + 0.5) / kGrid;
    const ProfilePoint p = evaluate(rows, d, prior, block_len, blocks);
    for (std::size_t k = 0; k < blocks; ++k) dj[k] = p.block[k] - p0.block[k];
    const double z = (p.total - p0.total) / std::max(sumSd(dj), 1e-300);
    h.profile_min_z = std::min(h.profile_min_z, z);
    h.profile_min_ratio = std::min(h.profile_min_ratio, p.total / std::max(p0.total, 1e-300));
  }
  // The local sigma: the sandwich at the estimate, var(J') / J''^2.
  const double step = 1.0 * kRadPerDeg;
  const ProfilePoint pp = evaluate(rows, step, prior, block_len, blocks);
  const ProfilePoint pm = evaluate(rows, -step, prior, block_len, blocks);
  const double curvature = (pp.total - 2.0 * p0.total + pm.total) / (step * step);
  std::vector<double> slope(blocks);
  for (std::size_t k = 0; k < blocks; ++k) slope[k] = (pp.block[k] - pm.block[k]) / (2.0 * step);
  if (curvature > 0.0) {
    h.sigma_deg = sumSd(slope) / curvature / kRadPerDeg;
    h.offset_deg = -(pp.total - pm.total) / (2.0 * step) / curvature / kRadPerDeg;
  }
  // A flat profile: the local sigma means nothing there (the estimate's
  // heading is where its start left it).
  if (!(h.profile_min_z >= kHeadingFlatZ)) h.sigma_deg = std::numeric_limits<double>::infinity();
  return h;
}

AccelerometerLag estimateAccelerometerLag(const HeadingSamples& s, const std::vector<Quat>& q1,
                                          const std::vector<Quat>& q2, const LinkCalibration& c,
                                          const std::vector<double>& solved) {
  const StageTimer timer("accelerometer-lag profile");
  AccelerometerLag out;
  std::optional<LinkProfile> lp = buildProfile(s, q1, q2, c);
  if (!lp) return out;
  std::vector<Row> rows = lp->rows;
  const double B = static_cast<double>(lp->blocks);
  // The cost with sensor i's specific force of row j given by force_i(j).
  const auto costWith = [&](const auto& force1, const auto& force2) {
    for (std::size_t j = 0; j < rows.size(); ++j) {
      Row& r = rows[j];
      r.u1 = r.R1 * (force1(j) - c.b1) + r.P1 * c.r1;
      r.u2 = r.R2 * (force2(j) - c.b2) + r.P2 * c.r2;
    }
    return evaluate(rows, 0.0, lp->prior, lp->block_len, lp->blocks);
  };
  const auto costAt = [&](double p1, double p2) {
    const double reach = kLagReach;
    const ShiftKernel k1 = shiftKernel(std::clamp(p1, -reach, reach), kLagProfileCutoff);
    const ShiftKernel k2 = shiftKernel(std::clamp(p2, -reach, reach), kLagProfileCutoff);
    return costWith([&](std::size_t j) { return shiftedForce(s, 1, j, k1); },
                    [&](std::size_t j) { return shiftedForce(s, 2, j, k2); });
  };
  // The drop from no shift to shifts `bp`, against its spread over the
  // blocks.
  const auto zAgainst = [&](const ProfilePoint& none, const ProfilePoint& bp) {
    std::vector<double> d(lp->blocks);
    double mean = 0.0;
    for (std::size_t k = 0; k < lp->blocks; ++k) {
      d[k] = none.block[k] - bp.block[k];
      mean += d[k];
    }
    mean /= B;
    double ss = 0.0;
    for (double x : d) ss += (x - mean) * (x - mean);
    const double sd = std::sqrt(ss * B / (B - 1.0));
    return sd > 0.0 ? (none.total - bp.total) / sd : 0.0;
  };
  // Both shifts together, first on whole samples: a common lag of both
  // accelerometers lies along a valley that one shift at a time does not
  // leave. Each sensor's force at each whole shift is read once, not once
  // per grid point (49 of them: 0.13 s of a 7-minute smooth's 1.0 s).
  const int R = kLagReach;
  std::array<std::vector<Vec3>, 2 * kLagReach + 1> whole1, whole2;
  for (int o = -R; o <= R; ++o) {
    const ShiftKernel k = shiftKernel(o, kLagProfileCutoff);
    auto& w1 = whole1[static_cast<std::size_t>(o + R)];
    auto& w2 = whole2[static_cast<std::size_t>(o + R)];
    w1.resize(rows.size());
    w2.resize(rows.size());
    for (std::size_t j = 0; j < rows.size(); ++j) {
      w1[j] = shiftedForce(s, 1, j, k);
      w2[j] = shiftedForce(s, 2, j, k);
    }
  }
  const std::size_t side = static_cast<std::size_t>(2 * R + 1);
  std::vector<ProfilePoint> grid(side * side);
  std::size_t at = 0;
  for (int i = -R; i <= R; ++i) {
    for (int j = -R; j <= R; ++j) {
      const std::size_t g = static_cast<std::size_t>(i + R) * side + static_cast<std::size_t>(j + R);
      const auto& w1 = whole1[static_cast<std::size_t>(i + R)];
      const auto& w2 = whole2[static_cast<std::size_t>(j + R)];
      grid[g] = costWith([&](std::size_t k) { return w1[k]; }, [&](std::size_t k) { return w2[k]; });
      if (grid[g].total < grid[at].total) at = g;
    }
  }
  const int bi = static_cast<int>(at / side) - R, bj = static_cast<int>(at % side) - R;
  const auto J = [&](int i, int j) {
    return grid[static_cast<std::size_t>(i + R) * side + static_cast<std::size_t>(j + R)].total;
  };
  // The cost is a narrow valley along equal shifts: a common lag turns
  // gravity by (w1 - w2) x g L, a difference misaligns the joint centre's
  // jerk (heel strikes) seen by the two, which a sample already misaligns
  // fully, so across the valley the cost is no quadratic. The common shift
  // from a parabola along the valley (the diagonal through the best), the
  // difference from where each axis's parabola puts the valley's floor.
  // (One parabola per axis for the lags themselves finds that floor at the
  // other's whole sample: 12 ms at 100 Hz found as 10 / 10, 8 as 10, 4 as
  // 0; simulate gait --vary --seed 2 --acc-lag L.)
  const auto vertex = [](double lo, double mid, double hi, double limit) {
    const double den = lo - 2.0 * mid + hi;
    return den > 0.0 ? std::clamp(0.5 * (lo - hi) / den, -limit, limit) : 0.0;
  };
  double best[3] = {0.0, static_cast<double>(bi), static_cast<double>(bj)};
  if (std::abs(bi) < R && std::abs(bj) < R) {
    const double c = vertex(J(bi - 1, bj - 1), J(bi, bj), J(bi + 1, bj + 1), 0.5);
    const double d1 = vertex(J(bi - 1, bj), J(bi, bj), J(bi + 1, bj), 0.5);
    const double d2 = vertex(J(bi, bj - 1), J(bi, bj), J(bi, bj + 1), 0.5);
    double mean = 0.5 * (bi + bj) + c;
    double diff = (bi - bj) + 0.5 * (d1 - d2);
    // Then on fractional shifts, along the valley and across it: within a
    // few tenths of a sample the cost is a parabola (a whole sample from
    // the floor it is not; 6 / 14 ms were found as 4.0 / 12.8 without).
    for (const double h : {0.25, 0.1}) {
      for (const bool along : {true, false}) {
        const auto at = [&](double e) {
          const double m = mean + (along ? e : 0.0), df = diff + (along ? 0.0 : e);
          return costAt(m + 0.5 * df, m - 0.5 * df).total;
        };
        const double e = h * vertex(at(-h), at(0.0), at(h), 2.0);
        (along ? mean : diff) += e;
      }
    }
    best[1] = std::clamp(mean + 0.5 * diff, -static_cast<double>(R), static_cast<double>(R));
    best[2] = std::clamp(mean - 0.5 * diff, -static_cast<double>(R), static_cast<double>(R));
  }
  // The drop from no shift to the best, against its spread over the blocks:
  // to the best whole sample, or to the refined shifts where that drops
  // more (a lag under half a sample has its best whole sample at none).
  const ProfilePoint& none = grid[static_cast<std::size_t>(R) * side + static_cast<std::size_t>(R)];
  const auto zOf = [&](const ProfilePoint& bp) { return zAgainst(none, bp); };
  double zz = zOf(grid[at]);
  if (best[1] != bi || best[2] != bj) zz = std::max(zz, zOf(costAt(best[1], best[2])));
  out.lag1_s = best[1] * s.dt;
  out.lag2_s = best[2] * s.dt;
  out.z1 = zz;
  out.z2 = zz;
  out.estimated = true;
  if (solved.size() == 2) {
    // The smoother's own estimate (LaggedLinkCost), with its z on the profile.
    out.profile_lag1_s = out.lag1_s;
    out.profile_lag2_s = out.lag2_s;
    out.lag1_s = solved[0];
    out.lag2_s = solved[1];
    out.z1 = out.z2 = zAgainst(none, costAt(solved[0] / s.dt, solved[1] / s.dt));
    out.jointly = true;
  }
  return out;
}

void checkMaxHeadingSigma(double max_sigma_deg) {
  if (!(max_sigma_deg >= 0.0) || !std::isfinite(max_sigma_deg)) {
    throw InputError::badSetting(Setting::MaxHeadingSigma, "must be >= 0 (0: no check)");
  }
}

std::string checkHeadingObservability(const HeadingObservability& h, double max_sigma_deg,
                                      const std::string& joint) {
  if (!h.computed()) return "";
  const std::string who = joint.empty() ? "" : "joint " + joint + ": ";
  const std::string sigma =
      std::isfinite(h.sigma_deg) ? fmt::format("{:.3g} deg", h.sigma_deg) : std::string("unbounded");
  if (max_sigma_deg > 0.0 && !(h.sigma_deg <= max_sigma_deg)) {
    const std::string why =
        h.profile_min_z >= kHeadingFlatZ
            ? fmt::format("heading 1-sigma {}, more than {:.3g} deg allowed", sigma, max_sigma_deg)
            : fmt::format("a heading 22.5 deg or more from the estimate's fits the link as well: "
                          "it raises the cost by {:.2g} times its spread, {:.3g} needed",
                          h.profile_min_z, kHeadingFlatZ);
    // Another heading fitting better than the estimate's also points at an
    // estimate the data contradict (e.g. a given r far from the truth).
    const std::string or_misfit =
        h.profile_min_ratio < 1.0
            ? fmt::format(", or the estimate does not fit the data (a heading 22.5 deg or more "
                          "away fits the link {:.1f} % better: a given r or biases the data "
                          "contradict, a wrong sampling rate or gyro unit?)",
                          100.0 * (1.0 - h.profile_min_ratio))
            : std::string();
    throw EstimationError(
        fmt::format("{}the motion does not determine the two sensors' relative heading (their "
                    "rotation about the vertical): along that rotation the link's cost is flat "
                    "({}), so the angles about the vertical would be arbitrary; the joint centre "
                    "stays put or moves only up and down (a hip on an ergometer saddle, an ankle "
                    "with the foot flat on the floor){}; record motion that moves it forwards or "
                    "sideways, or accept an arbitrary heading (max_heading_sigma_deg 0)",
                    who, why, or_misfit),
        Setting::MaxHeadingSigma);
  }
  if (!(h.profile_min_z >= kHeadingMinZ)) {
    return fmt::format(
        "{}the relative heading is only loosely determined by the motion: a heading 22.5 deg "
        "or more from the estimate's raises the link's cost by {:.2g} times its spread ({:.3g} "
        "wanted; 1-sigma {}), so the angles about the vertical may be off by tens of degrees; "
        "motion that moves the joint centre forwards or sideways determines it",
        who, h.profile_min_z, kHeadingMinZ, sigma);
  }
  if (!(h.sigma_deg <= kWarnHeadingSigmaDeg)) {
    return fmt::format(
        "{}the relative heading is only loosely determined by the motion (1-sigma {}): the "
        "angles about the vertical are uncertain by about as much",
        who, sigma);
  }
  return "";
}

}  // namespace jointkin
