#include "jointkin/estimation/heading_excitation.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

#include <fmt/format.h>

#include "jointkin/error.hpp"
#include "jointkin/math/quaternion.hpp"
#include "jointkin/model/imu_trial.hpp"
#include "jointkin/model/integrate.hpp"
#include "jointkin/model/joint_center_accel.hpp"
#include "jointkin/model/preprocess.hpp"
#include "jointkin/profile.hpp"

namespace jointkin {

namespace {

/// One average of B samples in its window's first frame: the horizontal
/// specific force before projection is d + A [r; b] + G w_s, w_s the gyro
/// bias correction of the block's segment.
struct Block {
  Eigen::Matrix<double, 3, 6> A = Eigen::Matrix<double, 3, 6>::Zero();
  Mat3 G = Mat3::Zero();
  Vec3 d = Vec3::Zero();
  std::size_t segment = 0;
};

}  // namespace

double sensorHeadingExcitation(const Eigen::Matrix3Xd& acc, const Eigen::Matrix3Xd& gyr,
                               const Eigen::Matrix3Xd& dgyr, double dt) {
  using Mat36 = Eigen::Matrix<double, 3, 6>;
  const auto n = static_cast<std::size_t>(acc.cols());
  const std::size_t B =
      std::max<std::size_t>(1, static_cast<std::size_t>(std::lround(kHeadingBlockS / dt)));
  const std::size_t per_window =
      std::max<std::size_t>(1, static_cast<std::size_t>(std::lround(kHeadingWindowS / (dt * B))));
  const std::size_t W = B * per_window;  // samples per window, whole blocks
  const std::size_t n_win = n / W;
  if (n_win == 0) return 0.0;
  const std::size_t seg_windows =
      std::max<std::size_t>(1, static_cast<std::size_t>(std::lround(kHeadingSegmentS / (W * dt))));
  const std::size_t n_seg = (n_win + seg_windows - 1) / seg_windows;
  // Each sample carried into its window's first frame by the gyro (the
  // smoother's own steps, link_model.hpp). A gyro-bias error w (the still
  // start's estimate, then the bias's drift: 0.003-0.01 rad/s over 3 min of
  // a consumer-grade gyro) turns that frame by D_k w, D_k = sum of the
  // rotations times dt since the window began, and leaks gravity into the
  // horizontal as a ramp [v_k x] D_k w (v_k ~ R_k y_k): slow, so it looked
  // like motion (up to 0.08 on a still hip with 2-s windows). A correction
  // per 30-s segment is fitted with the point and bias.
  auto forEachSample = [&](const auto& visit) {
    for (std::size_t w = 0; w < n_win; ++w) {
      Quat q = Quat::Identity();
      Mat3 D = Mat3::Zero();
      for (std::size_t k = w * W; k < (w + 1) * W; ++k) {
        const auto c = static_cast<Eigen::Index>(k);
        if (k > w * W) q = (q * quatExp(stepRotation(gyr.col(c - 1), gyr.col(c), dt))).normalized();
        const Mat3 R = q.toRotationMatrix();
        if (k > w * W) D += R * dt;
        Mat36 A;
        A.leftCols<3>() = R * leverMatrix(gyr.col(c), dgyr.col(c));
        A.rightCols<3>() = -R;
        const Vec3 d = R * Vec3(acc.col(c));
        visit(w, k, A, Mat3(skew(d) * D), d);
      }
    }
  };
  std::vector<Block> blocks(n_win * per_window);
  forEachSample([&](std::size_t w, std::size_t k, const Mat36& A, const Mat3& G, const Vec3& d) {
    Block& b = blocks[k / B];
    b.A += A / static_cast<double>(B);
    b.G += G / static_cast<double>(B);
    b.d += d / static_cast<double>(B);
    b.segment = w / seg_windows;
  });
  // The point, bias and gyro corrections with the least slow horizontal
  // energy: linear least squares at fixed window verticals, the verticals
  // from the mean specific force at the last x (3 rounds; they barely move
  // with x). A weak prior keeps x bounded where the motion does not fix it
  // (|r| = 0.5 m, |b| = 0.5 m/s^2 or a gyro correction of 0.05 rad/s costs
  // what 0.001 m/s^2 of slow acceleration does, far below any noise).
  const auto dim = static_cast<Eigen::Index>(6 + 3 * n_seg);
  Eigen::VectorXd x = Eigen::VectorXd::Zero(dim);
  // The point's specific force at x (a sample's or a block's terms).
  auto force = [&](const Vec3& d, const Mat36& A, const Mat3& G, std::size_t segment) {
    return Vec3(d + A * x.head<6>() + G * x.segment<3>(6 + 3 * static_cast<Eigen::Index>(segment)));
  };
  std::vector<Mat3> P(n_win, Mat3::Identity());
  auto verticals = [&]() {
    for (std::size_t w = 0; w < n_win; ++w) {
      Vec3 m = Vec3::Zero();
      for (std::size_t i = w * per_window; i < (w + 1) * per_window; ++i) m += force(blocks[i].d, blocks[i].A, blocks[i].G, blocks[i].segment);
      const Vec3 up = m.norm() > 0.0 ? Vec3(m.normalized()) : Vec3::UnitZ();
      P[w] = Mat3::Identity() - up * up.transpose();
    }
  };
  const double prior = static_cast<double>(blocks.size()) * 1e-6;
  Eigen::VectorXd prior_diag(dim);
  prior_diag.head<6>().setConstant(prior / 0.25);
  prior_diag.tail(dim - 6).setConstant(prior / (0.05 * 0.05));
  double e_slow = 0.0;
  for (int round = 0; round < 3; ++round) {
    verticals();
    Eigen::MatrixXd H = prior_diag.asDiagonal();
    Eigen::VectorXd g = Eigen::VectorXd::Zero(dim);
    double c = 0.0;
    Eigen::Matrix<double, 3, 9> J;
    for (std::size_t i = 0; i < blocks.size(); ++i) {
      const Block& b = blocks[i];
      const Mat3& Pw = P[i / per_window];
      J << Pw * b.A, Pw * b.G;
      const Vec3 Pd = Pw * b.d;
      const Eigen::Matrix<double, 9, 9> JtJ = J.transpose() * J;
      const Eigen::Matrix<double, 9, 1> Jtd = J.transpose() * Pd;
      const auto s = static_cast<Eigen::Index>(6 + 3 * b.segment);
      H.topLeftCorner<6, 6>() += JtJ.topLeftCorner<6, 6>();
      H.block<6, 3>(0, s) += JtJ.topRightCorner<6, 3>();
      H.block<3, 6>(s, 0) += JtJ.bottomLeftCorner<3, 6>();
      H.block<3, 3>(s, s) += JtJ.bottomRightCorner<3, 3>();
      g.head<6>() += Jtd.head<6>();
      g.segment<3>(s) += Jtd.tail<3>();
      c += Pd.squaredNorm();
    }
    x = -H.ldlt().solve(g);
    e_slow = std::max(0.0, static_cast<double>(B) * (c + g.dot(x)));
  }
  // The same point's horizontal energy at the full rate.
  verticals();
  double e_all = 0.0;
  forEachSample([&](std::size_t w, std::size_t, const Mat36& A, const Mat3& G, const Vec3& d) {
    e_all += (P[w] * force(d, A, G, w / seg_windows)).squaredNorm();
  });
  if (!(e_all > 0.0)) return 0.0;
  return std::max(0.0, e_slow / e_all - 1.0 / static_cast<double>(B));
}

HeadingExcitation headingExcitation(const ImuTrial& trial, const PreparedTrial& prep) {
  const StageTimer timer("heading excitation");
  HeadingExcitation h;
  h.sensor1 = sensorHeadingExcitation(trial.acc1, prep.gyr1, prep.dgyr1, trial.dt());
  h.sensor2 = sensorHeadingExcitation(trial.acc2, prep.gyr2, prep.dgyr2, trial.dt());
  return h;
}

void checkMinHeadingExcitation(double min_excitation) {
  if (!(min_excitation >= 0.0) || !std::isfinite(min_excitation)) {
    throw InputError::badSetting(Setting::MinHeadingExcitation, "must be >= 0 (0: no check)");
  }
}

void checkHeadingExcitation(const HeadingExcitation& h, double min_excitation) {
  if (min_excitation <= 0.0 || h.best() >= min_excitation) return;
  throw EstimationError(
      fmt::format("the motion does not determine the two sensors' relative heading (their "
                  "rotation about the vertical): the joint centre stays put or moves only up "
                  "and down (heading excitation {:.3f} from sensor 1, {:.3f} from sensor 2, at "
                  "least {:.3g} needed), so the angles about the vertical would be arbitrary; "
                  "record motion that moves the joint centre forwards or sideways (a hip on an "
                  "ergometer saddle or an ankle with the foot flat on the floor does not), or "
                  "switch the check off (min_heading_excitation 0)",
                  h.sensor1, h.sensor2, min_excitation),
      Setting::MinHeadingExcitation);
}

}  // namespace jointkin
