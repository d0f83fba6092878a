#include "jointkin/estimation/chain_filter.hpp"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace jointkin {

namespace {

/// Row-wise cross products: row i of the result is X.row(i) x u (X [u x]^T
/// in matrix form, at a third of the flops of the n x 3 by 3 x 3 product).
template <typename Derived>
Eigen::Matrix<double, Derived::RowsAtCompileTime, 3> rowsCross(const Eigen::MatrixBase<Derived>& X,
                                                               const Vec3& u) {
  Eigen::Matrix<double, Derived::RowsAtCompileTime, 3> out(X.rows(), 3);
  out.col(0) = X.col(1) * u.z() - X.col(2) * u.y();
  out.col(1) = X.col(2) * u.x() - X.col(0) * u.z();
  out.col(2) = X.col(0) * u.y() - X.col(1) * u.x();
  return out;
}

/// The upper triangle from the lower (both hold the same values up to
/// rounding), column by column: a third of the time of the triangular view's
/// transposed assignment for 24 x 24.
template <typename Matrix>
void symmetriseFromLower(Matrix& P) {
  const Eigen::Index n = P.rows();
  double* d = P.data();  // column-major
  for (Eigen::Index j = 1; j < n; ++j) {
    for (Eigen::Index i = 0; i < j; ++i) d[i + j * n] = d[j + i * n];
  }
}

}  // namespace

Eigen::MatrixXd initialChainCovariance(const FilterOptions& o, std::size_t sensors,
                                       std::size_t root) {
  const auto n = static_cast<Eigen::Index>(sensors);
  Eigen::MatrixXd P = Eigen::MatrixXd::Zero(6 * n, 6 * n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double s = static_cast<std::size_t>(i) == root ? o.init_sigma1 : o.init_sigma2;
    P.block<3, 3>(3 * i, 3 * i).diagonal().setConstant(s * s);
  }
  if (o.estimate_bias) {
    P.bottomRightCorner(3 * n, 3 * n).diagonal().setConstant(o.init_bias_sigma * o.init_bias_sigma);
  }
  return P;
}

template <int N>
ChainOrientationFilter<N>::ChainOrientationFilter(const FilterOptions& options, double dt,
                                                  std::vector<FilterLink> links,
                                                  const std::vector<double>& gyr_noise,
                                                  std::vector<Quat> q0, const MatP& P0,
                                                  std::vector<Vec3> b0)
    : opt_(options),
      dt_(dt),
      links_(std::move(links)),
      b_var_(options.estimate_bias ? dt * options.bias_random_walk * options.bias_random_walk
                                   : 0.0),
      q_(std::move(q0)),
      b_(std::move(b0)),
      P_(P0) {
  const std::size_t n = q_.size();
  if ((N != Eigen::Dynamic && n != static_cast<std::size_t>(N)) || gyr_noise.size() != n ||
      P_.rows() != static_cast<Eigen::Index>(6 * n) || P_.cols() != P_.rows()) {
    throw std::invalid_argument("ChainOrientationFilter: sizes do not match the sensors");
  }
  if (b_.empty()) b_.assign(n, Vec3::Zero());
  for (auto& q : q_) q.normalize();
  R_.resize(n);
  u_lp_.assign(2 * links_.size(), Vec3::Zero());
  lp_T_.assign(links_.size(), -1.0);
  lp_w_.assign(links_.size(), 1.0);
  q_var_.resize(n);
  for (std::size_t i = 0; i < n; ++i) q_var_[i] = dt * dt * gyr_noise[i] * gyr_noise[i];
  nis_.assign(links_.size(), 0.0);
  std::vector<std::vector<std::size_t>> children(n);
  for (const auto& l : links_) {
    if (l.parent >= n || l.child >= n || l.parent == l.child) {
      throw std::invalid_argument("ChainOrientationFilter: a link names no sensor");
    }
    children[l.parent].push_back(l.child);
  }
  for (const auto& l : links_) {
    std::vector<std::size_t> below = {l.child};
    for (std::size_t k = 0; k < below.size() && below.size() <= n; ++k) {
      for (const std::size_t c : children[below[k]]) below.push_back(c);
    }
    subtree_.push_back(std::move(below));
  }
}

template <int N>
void ChainOrientationFilter<N>::predict(const Vec3* phi, bool backward) {
  const double sign = backward ? -1.0 : 1.0;
  const std::size_t n = q_.size();
  const auto nb = static_cast<Eigen::Index>(3 * n);
  for (std::size_t i = 0; i < n; ++i) {
    q_[i] = (q_[i] * quatExp(sign * (phi[i] - dt_ * b_[i]))).normalized();
    R_[i] = q_[i].toRotationMatrix();  // also the update's linearisation point
  }
  rotations_valid_ = true;
  ++steps_since_update_;
  if (opt_.estimate_bias) {
    // P <- F P F^T with F = [I Gb; 0 I], Gb = blockdiag(G_i), G_i = -s T R_i,
    // with A = P_xx, Bt = P_bx = P_xb^T, C = P_bb (symmetric):
    //   Bt += C Gb^T,  A += Gb Z + (Gb Z)^T  with Z = Bt + 1/2 C Gb^T (the old Bt),
    // as Gb Bt + Bt^T Gb^T + Gb C Gb^T = Gb Z + (Gb Z)^T. C Gb^T by column
    // blocks (C_:,i G_i^T), Gb Z by row blocks; P_xb copied from P_bx.
    using MatB = Eigen::Matrix<double, kB, kB>;
    MatB CGt(nb, nb), E(nb, nb);
    for (std::size_t i = 0; i < n; ++i) {
      const auto r = static_cast<Eigen::Index>(3 * i);
      const Mat3 Gt = (-sign * dt_) * R_[i].transpose();
      CGt.template middleCols<3>(r).noalias() =
          P_.template block<kB, 3>(nb, nb + r, nb, 3).lazyProduct(Gt);
    }
    auto Bt = P_.template block<kB, kB>(nb, 0, nb, nb);
    const MatB Z = Bt + 0.5 * CGt;
    Bt += CGt;
    for (std::size_t i = 0; i < n; ++i) {
      const auto r = static_cast<Eigen::Index>(3 * i);
      E.template middleRows<3>(r).noalias() =
          ((-sign * dt_) * R_[i]).lazyProduct(Z.template middleRows<3>(r));
    }
    P_.template block<kB, kB>(0, 0, nb, nb) += E + E.transpose();
    P_.template block<kB, kB>(0, nb, nb, nb) = Bt.transpose();
    P_.template block<kB, kB>(nb, nb, nb, nb).diagonal().array() += b_var_;
  }
  for (std::size_t i = 0; i < n; ++i) {
    P_.template block<3, 3>(static_cast<Eigen::Index>(3 * i), static_cast<Eigen::Index>(3 * i))
        .diagonal()
        .array() += q_var_[i];
  }
}

template <int N>
void ChainOrientationFilter<N>::update(const Vec3* a) {
  const std::size_t n = q_.size();
  const auto nb = static_cast<Eigen::Index>(3 * n);
  if (!rotations_valid_) {
    for (std::size_t i = 0; i < n; ++i) R_[i] = q_[i].toRotationMatrix();
  }
  rotations_valid_ = false;  // q_ change below
  // The Jacobian's vectors (FilterOptions::jacobian_lowpass): first-order
  // low-pass in G over the time since the last update, per link and side.
  const double T = dt_ * static_cast<double>(std::max<std::size_t>(1, steps_since_update_));
  steps_since_update_ = 0;

  VecP dx = VecP::Zero(2 * nb);
  using MatD3 = Eigen::Matrix<double, kD, 3>;
  for (std::size_t j = 0; j < links_.size(); ++j) {
    const auto p = static_cast<Eigen::Index>(3 * links_[j].parent);
    const auto c = static_cast<Eigen::Index>(3 * links_[j].child);
    const Vec3 m_p = R_[links_[j].parent] * a[2 * j], m_c = R_[links_[j].child] * a[2 * j + 1];
    Vec3 e = m_p - m_c;  // linkResidual (link_model.hpp), the measured vectors
    // H's vectors.
    Vec3 u_p = m_p, u_c = m_c;
    if (const double hz = links_[j].jacobian_lowpass_hz; hz > 0.0) {
      Vec3 &lp = u_lp_[2 * j], &lc = u_lp_[2 * j + 1];
      if (T != lp_T_[j]) {  // the weight of a first-order low-pass over T
        lp_T_[j] = T;
        lp_w_[j] = 1.0 - std::exp(-2.0 * kPi * hz * T);
      }
      const double w = u_lp_valid_ ? lp_w_[j] : 1.0;
      u_p = lp += w * (m_p - lp);
      u_c = lc += w * (m_c - lc);
    }
    if (j > 0) {
      // At the state the earlier joints moved: e + H dx (H: -[u_p x], [u_c x]).
      e += dx.template segment<3>(p).cross(u_p) - dx.template segment<3>(c).cross(u_c);
    }
    const Vec3 y = -e;
    // P H^T: row i of P[:, p] [u_p x] is P(i, p) x u_p (the bias columns of H are zero).
    const MatD3 PHt =
        rowsCross(P_.template middleCols<3>(p), u_p) - rowsCross(P_.template middleCols<3>(c), u_c);
    const double r = links_[j].link_sigma * links_[j].link_sigma;
    Mat3 S;
    if (c == p + 3) {
      Eigen::Matrix<double, 3, 6> H;
      H << -skew(u_p), skew(u_c);
      S = H.lazyProduct(PHt.template middleRows<6>(p));
    } else {
      S = (-skew(u_p)).lazyProduct(PHt.template middleRows<3>(p)) +
          skew(u_c).lazyProduct(PHt.template middleRows<3>(c));
    }
    S.diagonal().array() += r;
    Mat3 Sinv = S.inverse();  // closed form for 3x3 (S is positive definite)
    nis_[j] = y.dot(Sinv * y);
    const double d = std::sqrt(std::max(0.0, nis_[j]));
    if (opt_.huber_k > 0.0 && d > opt_.huber_k) {
      // Huber weight k/d on the measurement: its variance grows by d/k.
      S.diagonal().array() += r * (d / opt_.huber_k - 1.0);
      Sinv = S.inverse();
      ++downweighted_;
    }
    const MatD3 K = PHt.lazyProduct(Sinv);
    dx.noalias() += K * y;
    P_ -= PHt.lazyProduct(K.transpose());  // = K S K^T, as K = P H^T S^-1
  }
  u_lp_valid_ = true;
  // Inject and reset: P <- J P J^T with J = I + M, M = 1/2 blockdiag([eta_i x], 0)
  // (Sola 2017, "Quaternion kinematics for the error-state Kalman filter",
  // eq. 287, for deviations in G).
  // P M^T: columns 3i..3i+2 are P[:, 3i..] (1/2 [eta_i x])^T, row-wise 1/2 eta_i x P(r, 3i..).
  Eigen::Matrix<double, kD, kB> PMt(2 * nb, nb);
  for (std::size_t i = 0; i < n; ++i) {
    const auto o = static_cast<Eigen::Index>(3 * i);
    const Vec3 eta = dx.template segment<3>(o);
    q_[i] = (quatExp(eta) * q_[i]).normalized();
    if (opt_.estimate_bias) b_[i] += dx.template segment<3>(nb + o);
    PMt.template middleCols<3>(o) = -0.5 * rowsCross(P_.template middleCols<3>(o), eta);
  }
  P_.leftCols(nb) += PMt;  // P J^T
  if (links_.size() == 1) {
    // One joint (two sensors): to first order, P + M P + (M P)^T, as the
    // two-sensor filter was validated (the dropped M P M^T is O(|eta|^2);
    // the exact reset moved its angles by up to 0.013 deg on 7-min gait and
    // 0.22 deg on dfjimu 3D_01, RMSE 1.358 -> 1.353 deg there).
    // Only the lower triangle is formed (the upper is copied from it
    // below): of (P M^T)^T, added to the top rows, its top-left block.
    P_.topLeftCorner(nb, nb) += PMt.topRows(nb).transpose();
  } else {
    // Joints one after another move the state further per sample: exact,
    // J (P J^T) = P J^T + M (P J^T). The first-order form lost definiteness
    // on a poor consumer-grade start (negative innovation variances, then a
    // storm of relocks and a 130-deg answer on simulated jogging). Rows
    // 3i..3i+2 gain 1/2 [eta_i x] times themselves, in the orientation
    // columns (a fixed-size block: faster than the lower triangle's columns
    // only, up to the block's last; the part above the diagonal is copied
    // from below at the end).
    for (std::size_t i = 0; i < n; ++i) {
      const auto o = static_cast<Eigen::Index>(3 * i);
      const Mat3 Mi = 0.5 * skew(dx.template segment<3>(o));
      const Eigen::Matrix<double, 3, kB> rows = P_.template block<3, kB>(o, 0, 3, nb);
      P_.template block<3, kB>(o, 0, 3, nb) += Mi.lazyProduct(rows);
    }
  }
  symmetriseFromLower(P_);
}

template <int N>
void ChainOrientationFilter<N>::relock(std::size_t j, const Mat3& C) {
  const Quat qc(C);
  // The window's Kabsch lands within some degrees of the truth: the
  // subtree's deviations get an uncertainty of at least 0.3 rad (17 deg) to
  // converge from there, and the gyro-bias corrections (learnt while the
  // lock was lost) their initial one; the correlations are dropped.
  const double s2 = std::max(opt_.init_sigma2, 0.3);
  for (const std::size_t i : subtree_[j]) {
    q_[i] = (qc * q_[i]).normalized();
    const auto o = static_cast<Eigen::Index>(3 * i);
    P_.template middleRows<3>(o).setZero();
    P_.template middleCols<3>(o).setZero();
    P_.template block<3, 3>(o, o).diagonal().setConstant(s2 * s2);
  }
  rotations_valid_ = false;
  u_lp_valid_ = false;  // the subtree's vectors in G turned with it
  if (opt_.estimate_bias) {
    const auto nb = static_cast<Eigen::Index>(3 * q_.size());
    P_.bottomRows(nb).setZero();
    P_.rightCols(nb).setZero();
    P_.bottomRightCorner(nb, nb).diagonal().setConstant(opt_.init_bias_sigma *
                                                        opt_.init_bias_sigma);
  }
}

template <int N>
Vec3 ChainOrientationFilter<N>::relativeSigma(std::size_t j) const {
  // q_SpSc = q_GSp* q_GSc: its deviation in G is eta_c - eta_p; in the
  // parent's coordinates R_SpG (eta_c - eta_p).
  const auto p = static_cast<Eigen::Index>(3 * links_[j].parent);
  const auto c = static_cast<Eigen::Index>(3 * links_[j].child);
  const Mat3 C = P_.template block<3, 3>(p, p) + P_.template block<3, 3>(c, c) -
                 P_.template block<3, 3>(p, c) - P_.template block<3, 3>(c, p);
  const Mat3 R = q_[links_[j].parent].toRotationMatrix();
  // diag(R^T C R)_i = r_i^T C r_i, r_i the columns of R.
  return (R.array() * (C * R).array()).colwise().sum().transpose().cwiseMax(0.0).cwiseSqrt();
}

template class ChainOrientationFilter<2>;
template class ChainOrientationFilter<3>;
template class ChainOrientationFilter<4>;
template class ChainOrientationFilter<5>;
template class ChainOrientationFilter<Eigen::Dynamic>;

}  // namespace jointkin
