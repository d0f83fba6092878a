// jointkin: the residuals of Opt.-algorithm 2 (paper eq. 8) as Ceres cost
// functions with analytic Jacobians.
//
// Parameter blocks are unit quaternions q_GSi[t], SCALAR FIRST [w, x, y, z],
// on ceres::QuaternionManifold (Plus(q, d) = exp(2d) (x) q: a LEFT
// perturbation in G). Each Jacobian is derived for the left rotation vector
// eta (link_model.hpp) and handed to Ceres in ambient coordinates by
// ambientFromLeftJacobian (math/so3.hpp); tests check every one against
// numeric differentiation on the manifold.
#pragma once

#include <ceres/sized_cost_function.h>

#include "jointkin/estimation/link_model.hpp"
#include "jointkin/estimation/vector_priors.hpp"

namespace jointkin {

inline Quat quatFromParams(const double* p) { return Quat(p[0], p[1], p[2], p[3]); }

// Link between the sensors at one sample (paper eq. 4, a_jc from eq. 5),
// in sensor 1's frame (linkResidualInS1: the same norm, so the same cost and
// robust loss, but invariant to the free common rotation):
//   e = s R_GS1^T (R_GS1 a_jc,1 - R_GS2 a_jc,2)              [unitless]
// s = 1 / sigma_link [s^2/m] (square-root information, isotropic).
// Parameters: q_GS1[t], q_GS2[t]. The robust loss is set on this block.
class LinkCost final : public ceres::SizedCostFunction<3, 4, 4> {
 public:
  LinkCost(const Vec3& a1, const Vec3& a2, double sqrt_info) : a1_(a1), a2_(a2), s_(sqrt_info) {}

  bool Evaluate(double const* const* p, double* residuals, double** jacobians) const override {
    const Quat q1 = quatFromParams(p[0]), q2 = quatFromParams(p[1]);
    Mat3 J1, J2;
    const Vec3 e =
        linkResidualInS1(q1.toRotationMatrix(), a1_, q2.toRotationMatrix(), a2_, &J1, &J2);
    Eigen::Map<Vec3>{residuals} = s_ * e;
    if (jacobians) {
      if (jacobians[0]) ambientFromLeftJacobian<3>(s_ * J1, q1, jacobians[0]);
      if (jacobians[1]) ambientFromLeftJacobian<3>(s_ * J2, q2, jacobians[1]);
    }
    return true;
  }

 private:
  const Vec3 a1_, a2_;
  const double s_;
};

// The link with the calibration as unknowns (paper eq. 4 with eq. 5 written
// out): the joint's r = [r_p; r_c] (shared by all samples) and the two
// sensors' accelerometer biases b_p, b_c (each shared by all its joints),
//   e = s R_GSp^T (R_GSp (y_p - b_p + K_p r_p) - R_GSc (y_c - b_c + K_c r_c))   [unitless]
// (in the parent's frame, as LinkCost), linear in them:  de/dr = s [K_p,
// -R_pc K_c],  de/db_p = -s I,  de/db_c = s R_pc  (R_pc = R_GSp^T R_GSc);
// in the orientations as LinkCost with u_c = R_GSc a_jc,c.
// Parameters: q_GSp[t], q_GSc[t], r, b_p, b_c.
class CalibratedLinkCost final : public ceres::SizedCostFunction<3, 4, 4, 6, 3, 3> {
 public:
  CalibratedLinkCost(const Vec3& y1, const Mat3& K1, const Vec3& y2, const Mat3& K2,
                     double sqrt_info)
      : y1_(y1), y2_(y2), K1_(K1), K2_(K2), s_(sqrt_info) {}

  bool Evaluate(double const* const* p, double* residuals, double** jacobians) const override {
    evaluateCalibratedLink(p, y1_, K1_, y2_, K2_, s_, residuals, jacobians);
    return true;
  }

  /// The residual and the Jacobians of blocks 0-4 (q_GSp, q_GSc, r, b_p,
  /// b_c) at the specific forces y1, y2; returns R_pc = R_GSp^T R_GSc.
  static Mat3 evaluateCalibratedLink(double const* const* p, const Vec3& y1, const Mat3& K1,
                                     const Vec3& y2, const Mat3& K2, double s, double* residuals,
                                     double** jacobians) {
    const Quat q1 = quatFromParams(p[0]), q2 = quatFromParams(p[1]);
    const Eigen::Map<const Vec3> r1(p[2]), r2(p[2] + 3), b1(p[3]), b2(p[4]);
    const Vec3 a1 = y1 - b1 + K1 * r1, a2 = y2 - b2 + K2 * r2;
    const Mat3 R1 = q1.toRotationMatrix(), R2 = q2.toRotationMatrix();
    Mat3 J1, J2;
    const Vec3 e = linkResidualInS1(R1, a1, R2, a2, &J1, &J2);
    Eigen::Map<Vec3>{residuals} = s * e;
    const Mat3 R12 = R1.transpose() * R2;
    if (jacobians) {
      using Map3 = Eigen::Map<Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>;
      if (jacobians[0]) ambientFromLeftJacobian<3>(s * J1, q1, jacobians[0]);
      if (jacobians[1]) ambientFromLeftJacobian<3>(s * J2, q2, jacobians[1]);
      if (jacobians[2]) {
        Eigen::Map<Eigen::Matrix<double, 3, 6, Eigen::RowMajor>> Jr(jacobians[2]);
        Jr.leftCols<3>() = s * K1;
        Jr.rightCols<3>() = -s * R12 * K2;
      }
      if (jacobians[3]) Map3{jacobians[3]} = -s * Mat3::Identity();
      if (jacobians[4]) Map3{jacobians[4]} = s * R12;
    }
    return R12;
  }

 private:
  const Vec3 y1_, y2_;
  const Mat3 K1_, K2_;
  const double s_;
};

// The calibrated link with each accelerometer's lag L behind its own gyro
// as two more unknowns (seconds, one per sensor, shared by all samples): a
// sample y(t) holds the specific force of t - L, so the force at t is
// y(t + L), to first order y + L dy/dt (dy/dt from the samples either side),
//   e = CalibratedLinkCost's e at y_p + L_p dy_p/dt, y_c + L_c dy_c/dt,
//   de/dL_p = s dy_p/dt,  de/dL_c = -s R_pc dy_c/dt.
// First order is enough where the pipeline's rounds shift the raw samples by
// the lag found and solve again: each round's lag is what the last left.
// Parameters: q_GSp[t], q_GSc[t], r, b_p, b_c, L_p, L_c.
class LaggedLinkCost final : public ceres::SizedCostFunction<3, 4, 4, 6, 3, 3, 1, 1> {
 public:
  LaggedLinkCost(const Vec3& y1, const Vec3& dy1, const Mat3& K1, const Vec3& y2, const Vec3& dy2,
                 const Mat3& K2, double sqrt_info)
      : y1_(y1), y2_(y2), dy1_(dy1), dy2_(dy2), K1_(K1), K2_(K2), s_(sqrt_info) {}

  bool Evaluate(double const* const* p, double* residuals, double** jacobians) const override {
    const Mat3 R12 = CalibratedLinkCost::evaluateCalibratedLink(
        p, y1_ + p[5][0] * dy1_, K1_, y2_ + p[6][0] * dy2_, K2_, s_, residuals, jacobians);
    if (jacobians) {
      if (jacobians[5]) Eigen::Map<Vec3>{jacobians[5]} = s_ * dy1_;
      if (jacobians[6]) Eigen::Map<Vec3>{jacobians[6]} = -s_ * R12 * dy2_;
    }
    return true;
  }

 private:
  const Vec3 y1_, y2_, dy1_, dy2_;
  const Mat3 K1_, K2_;
  const double s_;
};

// A zero-mean Gaussian prior on a scalar block: e = x / sigma.  [unitless]
class ScalarPriorCost final : public ceres::SizedCostFunction<1, 1> {
 public:
  explicit ScalarPriorCost(double sigma) : inv_(1.0 / sigma) {}
  bool Evaluate(double const* const* p, double* residuals, double** jacobians) const override {
    residuals[0] = inv_ * p[0][0];
    if (jacobians && jacobians[0]) jacobians[0][0] = inv_;
    return true;
  }

 private:
  const double inv_;
};

// Gaussian prior on an N-vector block: e = L (c - c0), L^T L = the prior
// information (on a joint's r: weak, strong along a hinge's unobservable
// direction).                                                  [unitless]
template <int N>
class GaussianPriorCost final : public ceres::SizedCostFunction<N, N> {
 public:
  using MatN = Eigen::Matrix<double, N, N>;
  using VecN = Eigen::Matrix<double, N, 1>;
  GaussianPriorCost(const VecN& c0, const MatN& sqrt_info) : c0_(c0), L_(sqrt_info) {}

  bool Evaluate(double const* const* p, double* residuals, double** jacobians) const override {
    const Eigen::Map<const VecN> c(p[0]);
    Eigen::Map<VecN>{residuals} = L_ * (c - c0_);
    if (jacobians && jacobians[0]) {
      Eigen::Map<Eigen::Matrix<double, N, N, Eigen::RowMajor>>{jacobians[0]} = L_;
    }
    return true;
  }

 private:
  const VecN c0_;
  const MatN L_;
};

// Gaussian prior on two 3-vector blocks together (a joint's two biases):
// e = L ([x1; x2] - c0); L may be rank-deficient (a prior on some
// directions only).                                            [unitless]
class SubspacePriorCost final : public ceres::SizedCostFunction<6, 3, 3> {
 public:
  using Vec6 = Eigen::Matrix<double, 6, 1>;
  using Mat6 = Eigen::Matrix<double, 6, 6>;
  SubspacePriorCost(const Vec6& c0, const Mat6& L) : c0_(c0), L_(L) {}

  bool Evaluate(double const* const* p, double* residuals, double** jacobians) const override {
    Vec6 c;
    c << Eigen::Map<const Eigen::Vector3d>(p[0]), Eigen::Map<const Eigen::Vector3d>(p[1]);
    Eigen::Map<Vec6>{residuals} = L_ * (c - c0_);
    using M = Eigen::Map<Eigen::Matrix<double, 6, 3, Eigen::RowMajor>>;
    if (jacobians && jacobians[0]) M{jacobians[0]} = L_.leftCols<3>();
    if (jacobians && jacobians[1]) M{jacobians[1]} = L_.rightCols<3>();
    return true;
  }

 private:
  const Vec6 c0_;
  const Mat6 L_;
};

// Gyroscope dynamics of one sensor between t-1 and t (paper eq. 2 with the
// rates at both ends; Kok et al. 2017, sec. 4), with a correction db of the
// gyro bias removed in preprocessing:
//   phi' = phi - T db,   e = s Log((R_t-1 Exp(phi'))^T R_t)   [unitless]
// in the body frame of the predicted orientation (dynamicsResidualInBody:
// the norm of the G-frame Log(R_t Exp(phi')^T R_t-1^T), invariant to the
// free common rotation). s = 1 / (sigma_w T) [1/rad]: the rotation over one
// step carries the gyro noise integrated over T. Parameters: q_GSi[t-1],
// q_GSi[t], db_i [rad/s] (S_i frame). Jacobian in db (Exp(phi' + d) ~
// Exp(phi') Exp(Jr(phi') d), d = -T db, then Log(Exp(x) Exp(e)) ~ e + Jl^-1(e) x):
//   de/d(db) = s T Jl^-1(e) Jr(phi').
class DynamicsCost final : public ceres::SizedCostFunction<3, 4, 4, 3> {
 public:
  DynamicsCost(const Vec3& phi, double dt, double sqrt_info) : phi_(phi), dt_(dt), s_(sqrt_info) {}

  bool Evaluate(double const* const* p, double* residuals, double** jacobians) const override {
    const Quat q_prev = quatFromParams(p[0]), q_t = quatFromParams(p[1]);
    const Eigen::Map<const Vec3> db(p[2]);
    const Vec3 phi = phi_ - dt_ * db;
    Mat3 Jp, Jt;
    const bool want = jacobians != nullptr;
    const Vec3 e = dynamicsResidualInBody(q_prev, q_t, quatExp(phi), want ? &Jp : nullptr,
                                          want ? &Jt : nullptr);
    Eigen::Map<Vec3>{residuals} = s_ * e;
    if (want) {
      if (jacobians[0]) ambientFromLeftJacobian<3>(Mat3(s_ * Jp), q_prev, jacobians[0]);
      if (jacobians[1]) ambientFromLeftJacobian<3>(Mat3(s_ * Jt), q_t, jacobians[1]);
      if (jacobians[2]) {
        Eigen::Map<Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> Jb(jacobians[2]);
        Jb = (s_ * dt_) * leftJacobianInverse(e) * rightJacobian(phi);
      }
    }
    return true;
  }

 private:
  const Vec3 phi_;
  const double dt_, s_;
};

// Prior on an orientation (paper eq. 8, "initial"):
//   e = s Log(R R_prior^T)                                   [unitless]
// s = 1 / sigma_init [1/rad]. On q_GS1[0] it fixes the gauge: without a
// magnetometer the problem is invariant to any common rotation of G.
class OrientationPriorCost final : public ceres::SizedCostFunction<3, 4> {
 public:
  OrientationPriorCost(const Quat& prior, double sqrt_info) : prior_(prior), s_(sqrt_info) {}

  bool Evaluate(double const* const* p, double* residuals, double** jacobians) const override {
    const Quat q = quatFromParams(p[0]);
    const Vec3 e = quatLog(q * prior_.conjugate());
    Eigen::Map<Vec3>{residuals} = s_ * e;
    if (jacobians && jacobians[0]) {
      ambientFromLeftJacobian<3>(Mat3(s_ * leftJacobianInverse(e)), q, jacobians[0]);
    }
    return true;
  }

 private:
  const Quat prior_;
  const double s_;
};

}  // namespace jointkin
