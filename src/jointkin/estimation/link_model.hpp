// jointkin: the model both estimators share (paper section II), one
// implementation for the filter and the smoother.
//
// Frames: q_GSi maps S_i to the (arbitrary) global frame G. Deviations are
// LEFT rotation vectors in G: R_GSi = exp([eta_i x]) R~_GSi (the convention
// of ceres::QuaternionManifold).
//
// Link (paper eq. 4): the joint centre has one acceleration,
//   e_link = R_GS1 a_jc,1 - R_GS2 a_jc,2 = 0 + noise      [m/s^2]
// with a_jc,i = y_a,i + K_i r_i (eq. 5, our sign). With u_i = R~_GSi a_jc,i:
//   de/deta_1 = -[u_1 x],   de/deta_2 = +[u_2 x]          (eq. 7/9 in left form)
//
// Dynamics (eq. 2, with the rates at both ends of the step: the paper's
// T*y_w,t-1 step lags half a sample):
//   q_t = q_t-1 (x) exp(phi_t),  phi_t = stepRotation(w_t-1, w_t, T)   (body frame)
//   e_w = Log(R_t Exp(phi)^T R_t-1^T)                     [rad], in G
//   de/deta_t = Jl^-1(e),  de/deta_t-1 = -Jr^-1(e)
#pragma once

#include <Eigen/Core>

#include "jointkin/math/quaternion.hpp"
#include "jointkin/math/so3.hpp"
#include "jointkin/model/imu_trial.hpp"
#include "jointkin/model/integrate.hpp"
#include "jointkin/model/joint_center_accel.hpp"
#include "jointkin/model/preprocess.hpp"

namespace jointkin {

/// The calibration of the link: joint-centre vectors and constant
/// accelerometer biases, c = [r1; r2; b1; b2] (the smoother's 12-vector block).
struct LinkCalibration {
  Vec3 r1 = Vec3::Zero(), r2 = Vec3::Zero();  ///< sensor -> joint centre [m], sensor frames
  Vec3 b1 = Vec3::Zero(), b2 = Vec3::Zero();  ///< accelerometer biases [m/s^2], sensor frames
  Eigen::Matrix<double, 12, 1> stacked() const {
    Eigen::Matrix<double, 12, 1> c;
    c << r1, r2, b1, b2;
    return c;
  }
  static LinkCalibration fromStacked(const double* c) {
    LinkCalibration k;
    k.r1 = Vec3(c[0], c[1], c[2]);
    k.r2 = Vec3(c[3], c[4], c[5]);
    k.b1 = Vec3(c[6], c[7], c[8]);
    k.b2 = Vec3(c[9], c[10], c[11]);
    return k;
  }
};

/// Everything the estimators read per sample, in the sensor frames.
struct LinkInputs {
  Eigen::Matrix3Xd a1, a2;       ///< joint-centre specific force a_jc,i at `calibration` [m/s^2]
  Eigen::Matrix3Xd y1, y2;       ///< measured specific force y_a,i [m/s^2]
  std::vector<Mat3> K1, K2;      ///< K_i = [w x]^2 + [dw x] (a_jc,i = y_a,i - b_i + K_i r_i)
  /// The error estimate of K_i's dw (PreparedTrial::dgyr_err1/2) [rad/s^2]:
  /// a_jc,i is uncertain by about dw_err x r_i where the sampling does not
  /// resolve the rates (linkDerivativeVariance).
  Eigen::Matrix3Xd dw_err1, dw_err2;
  std::vector<Vec3> phi1, phi2;  ///< step rotation phi_t of t-1 -> t (phi[0] = 0) [rad]
  std::vector<Quat> dq1, dq2;    ///< exp(phi_t) (dq[0] = identity)
  /// The 1-sigma of the gyro bias removed from the rates (PreparedTrial::
  /// gyr_bias_sigma1/2) [rad/s]; 0 = not known (no still start).
  double gyr_bias_sigma1 = 0.0, gyr_bias_sigma2 = 0.0;
  double dt = 0.0;               ///< [s]
  LinkCalibration calibration;   ///< r and biases that a1, a2 were formed with
  std::size_t size() const { return static_cast<std::size_t>(a1.cols()); }

  /// Forms a1, a2 anew for another calibration.
  void recalibrate(const LinkCalibration& c) {
    calibration = c;
    for (Eigen::Index k = 0; k < a1.cols(); ++k) {
      const auto i = static_cast<std::size_t>(k);
      a1.col(k) = y1.col(k) - c.b1 + K1[i] * c.r1;
      a2.col(k) = y2.col(k) - c.b2 + K2[i] * c.r2;
    }
  }
};

/// a_jc for both sensors and the gyro steps, from a prepared trial, r and
/// the accelerometer biases b_i (removed: a_jc,i = y_a,i - b_i + K_i r_i).
/// K uses prep.dgyr (the angular acceleration of preprocessing).
inline LinkInputs makeLinkInputs(const ImuTrial& trial, const PreparedTrial& prep, const Vec3& r1,
                                 const Vec3& r2, const Vec3& acc_bias1 = Vec3::Zero(),
                                 const Vec3& acc_bias2 = Vec3::Zero()) {
  LinkInputs in;
  in.dt = trial.dt();
  const std::size_t n = trial.size();
  in.y1 = trial.acc1;
  in.y2 = trial.acc2;
  in.dw_err1 = prep.dgyr_err1;
  in.dw_err2 = prep.dgyr_err2;
  in.gyr_bias_sigma1 = prep.gyr_bias_sigma1;
  in.gyr_bias_sigma2 = prep.gyr_bias_sigma2;
  in.a1.resize(3, static_cast<Eigen::Index>(n));
  in.a2.resize(3, static_cast<Eigen::Index>(n));
  in.K1.resize(n);
  in.K2.resize(n);
  for (std::size_t k = 0; k < n; ++k) {
    const auto c = static_cast<Eigen::Index>(k);
    in.K1[k] = leverMatrix(prep.gyr1.col(c), prep.dgyr1.col(c));
    in.K2[k] = leverMatrix(prep.gyr2.col(c), prep.dgyr2.col(c));
  }
  LinkCalibration cal;
  cal.r1 = r1;
  cal.r2 = r2;
  cal.b1 = acc_bias1;
  cal.b2 = acc_bias2;
  in.recalibrate(cal);
  in.phi1.assign(n, Vec3::Zero());
  in.phi2.assign(n, Vec3::Zero());
  in.dq1.assign(n, Quat::Identity());
  in.dq2.assign(n, Quat::Identity());
  for (std::size_t k = 1; k < n; ++k) {
    const auto c = static_cast<Eigen::Index>(k);
    in.phi1[k] = stepRotation(prep.gyr1.col(c - 1), prep.gyr1.col(c), in.dt);
    in.phi2[k] = stepRotation(prep.gyr2.col(c - 1), prep.gyr2.col(c), in.dt);
    in.dq1[k] = quatExp(in.phi1[k]);
    in.dq2[k] = quatExp(in.phi2[k]);
  }
  return in;
}

/// The variance per axis that gyro noise adds to the link residual through
/// the lever term [dw x] r of each a_jc (eq. 5): dw's noise is isotropic
/// with std sdw_i (angularAccelerationNoiseGain times the gyro noise), and
/// [dw x] r spreads |r|^2 sdw^2 over the two axes across r: per axis
/// 2/3 (sdw_1^2 |r_1|^2 + sdw_2^2 |r_2|^2) [(m/s^2)^2].
inline double leverNoiseVariance(double sdw1, const Vec3& r1, double sdw2, const Vec3& r2) {
  return 2.0 / 3.0 * (sdw1 * sdw1 * r1.squaredNorm() + sdw2 * sdw2 * r2.squaredNorm());
}

/// The variance the angular acceleration's error adds to one sample's link
/// residual, |dw_err_p x r_p|^2 + |dw_err_c x r_c|^2 [(m/s^2)^2]: the
/// lever term [dw x] r of each a_jc (eq. 5) carries dw's error times r.
/// Zero where the error estimates are empty.
inline double linkDerivativeVariance(const Eigen::Matrix3Xd& err_p, const Vec3& r_p,
                                     const Eigen::Matrix3Xd& err_c, const Vec3& r_c,
                                     Eigen::Index k) {
  double v = 0.0;
  if (err_p.cols() > k) v += Vec3(err_p.col(k)).cross(r_p).squaredNorm();
  if (err_c.cols() > k) v += Vec3(err_c.col(k)).cross(r_c).squaredNorm();
  return v;
}

/// e_link and its left-perturbation Jacobians (may be null).
inline Vec3 linkResidual(const Mat3& R_GS1, const Vec3& a1, const Mat3& R_GS2, const Vec3& a2,
                         Mat3* J1 = nullptr, Mat3* J2 = nullptr) {
  const Vec3 u1 = R_GS1 * a1, u2 = R_GS2 * a2;
  if (J1) *J1 = -skew(u1);
  if (J2) *J2 = skew(u2);
  return u1 - u2;
}

/// The link in sensor 1's frame, e = R_GS1^T (R_GS1 a1 - R_GS2 a2) = a1 -
/// R_S1S2 a2 (the same norm as linkResidual), and its left-perturbation
/// Jacobians: -R_GS1^T [u2 x] and R_GS1^T [u2 x], u2 = R_GS2 a2. A common
/// rotation of both sensors (the free global frame) leaves it unchanged;
/// the G-frame vector turns with it, and Gauss-Newton then sees a curvature
/// |e|^2 along such rotations that the cost does not have.
inline Vec3 linkResidualInS1(const Mat3& R_GS1, const Vec3& a1, const Mat3& R_GS2, const Vec3& a2,
                             Mat3* J1 = nullptr, Mat3* J2 = nullptr) {
  const Vec3 u2 = R_GS2 * a2;
  if (J1 || J2) {
    const Mat3 S = R_GS1.transpose() * skew(u2);
    if (J1) *J1 = -S;
    if (J2) *J2 = S;
  }
  return a1 - R_GS1.transpose() * u2;
}

/// The same in the body frame of the predicted orientation P = R_prev Exp(phi):
/// e_b = Log(P^T R_t) = P^T e_w (the same norm), and its left-perturbation
/// Jacobians: d/d(eta_t) = Jr^-1(e_b) R_t^T, d/d(eta_prev) = -Jr^-1(e_b) R_t^T.
/// Invariant to a common rotation of the two orientations, as linkResidualInS1.
inline Vec3 dynamicsResidualInBody(const Quat& q_prev, const Quat& q_t, const Quat& dq,
                                   Mat3* J_prev = nullptr, Mat3* J_t = nullptr) {
  const Vec3 e = quatLog(dq.conjugate() * q_prev.conjugate() * q_t);
  if (J_prev || J_t) {
    const Mat3 J = rightJacobianInverse(e) * q_t.toRotationMatrix().transpose();
    if (J_t) *J_t = J;
    if (J_prev) *J_prev = -J;
  }
  return e;
}

/// e_w = Log(q_t (x) dq* (x) q_prev*) [rad] and its Jacobians (may be null).
inline Vec3 dynamicsResidual(const Quat& q_prev, const Quat& q_t, const Quat& dq,
                             Mat3* J_prev = nullptr, Mat3* J_t = nullptr) {
  const Vec3 e = quatLog(q_t * dq.conjugate() * q_prev.conjugate());
  if (J_t) *J_t = leftJacobianInverse(e);
  if (J_prev) *J_prev = -rightJacobianInverse(e);
  return e;
}

}  // namespace jointkin
