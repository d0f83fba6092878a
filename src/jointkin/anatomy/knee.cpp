#include "jointkin/anatomy/knee.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <optional>
#include <tuple>

#include "jointkin/error.hpp"
#include "jointkin/math/euler.hpp"
#include "jointkin/math/stats.hpp"
#include "jointkin/model/integrate.hpp"
#include "jointkin/model/preprocess.hpp"

namespace jointkin {

namespace {

const EulerSequence kJcs = EulerSequence::parse("yxz");

std::string fmt1(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.1f", v);
  return b;
}

/// Principal axis of sum w w^T: the unit eigenvector of the largest
/// eigenvalue, and the eigenvalues (ascending).
struct Principal {
  Vec3 axis = Vec3::UnitY();
  Vec3 eigenvalues = Vec3::Zero();
};
Principal principalAxis(const Mat3& M) {
  const Eigen::SelfAdjointEigenSolver<Mat3> es(M);
  return {es.eigenvectors().col(2).normalized(), es.eigenvalues()};
}

double angleBetweenAxesDeg(const Vec3& a, const Vec3& b) {
  return std::acos(std::clamp(std::abs(a.normalized().dot(b.normalized())), 0.0, 1.0)) *
         kDegPerRad;
}

/// The mean of unit quaternions, each added with the sign that agrees with
/// the sum so far (q and -q are one rotation).
struct QuatMean {
  Eigen::Vector4d sum = Eigen::Vector4d::Zero();
  std::size_t count = 0;
  void add(const Quat& q) {
    const Eigen::Vector4d v = q.coeffs();
    sum += count++ > 0 && v.dot(sum) < 0 ? Eigen::Vector4d(-v) : v;
  }
  Quat mean() const {
    Quat m;
    m.coeffs() = sum.normalized();
    return m;
  }
};

/// The femur frame in S1: z from the pose's gravity, y from j1 made normal to it.
Mat3 femurFrame(const Vec3& z_F, const Vec3& j1) {
  const Vec3 y = (j1 - j1.dot(z_F) * z_F).normalized();
  Mat3 R;
  R.col(0) = y.cross(z_F);
  R.col(1) = y;
  R.col(2) = z_F;
  return R;
}

/// Angle [deg] of v's sagittal (x-z) projection from the direction (0, 0, sz).
double sagittalAngleDeg(const Vec3& v, double sz) {
  return std::abs(std::atan2(v.x(), sz * v.z())) * kDegPerRad;
}

}  // namespace

Vec3 kneeAngles(const Mat3& R_FT, Side side) {
  Vec3 a = eulerFromRotation(R_FT, kJcs);  // (flexion, b, c) of Ry Rx Rz
  if (side == Side::Left) {
    a[1] = -a[1];
    a[2] = -a[2];
  }
  return a;
}

Vec3 kneeAnglesDeg(const Quat& q_S1S2, const KneeCalibration& c) {
  const Mat3 R_FT =
      c.q_S1F.toRotationMatrix().transpose() * q_S1S2.toRotationMatrix() * c.q_S2T.toRotationMatrix();
  return kneeAngles(R_FT, c.side) * kDegPerRad;
}

Vec3 kneeAngleSigmaDeg(const Quat& q_S1S2, const Vec3& sigma_rel_rad, const KneeCalibration& c) {
  // Numerical Jacobian of the angles with respect to a small rotation of
  // q_S1S2 about S1's axes (left perturbation, as the filter's sigma).
  const double h = 1e-6;
  const Vec3 a0 = kneeAnglesDeg(q_S1S2, c);
  Vec3 var = Vec3::Zero();
  for (int i = 0; i < 3; ++i) {
    const Vec3 d = h * Vec3::Unit(i);
    Vec3 da = kneeAnglesDeg((quatExp(d) * q_S1S2).normalized(), c) - a0;
    for (int j = 0; j < 3; ++j) {
      if (da[j] > 180.0) da[j] -= 360.0;
      if (da[j] < -180.0) da[j] += 360.0;
    }
    var += (da / h * sigma_rel_rad[i]).cwiseAbs2();
  }
  return var.cwiseSqrt();
}

std::pair<std::size_t, std::size_t> poseSamples(const ImuTrial& trial, const KneeCalibrationOptions& o) {
  if (!o.pose) return {0, 0};
  const std::size_t n = trial.size();
  const auto [b, e] = *o.pose;
  std::size_t p0 = 0;
  while (p0 < n && trial.t[p0] < b) ++p0;
  std::size_t p1 = p0;
  while (p1 < n && trial.t[p1] <= e) ++p1;
  if (p1 - p0 < 10) {
    throw InputError::badSetting(
        Setting::CalibPose, "the pose " + fmt1(b) + ":" + fmt1(e) + " s holds " +
                                std::to_string(p1 - p0) + " samples of the trial (" +
                                fmt1(n ? trial.t.front() : 0.0) + " to " +
                                fmt1(n ? trial.t.back() : 0.0) + " s); at least 10 needed");
  }
  return {p0, p1};
}

void checkKneeCalibrationOptions(const KneeCalibrationOptions& o) {
  if (o.given && o.given->side != o.side) {
    throw InputError::badSetting(Setting::Side, std::string("the given knee calibration is of a ") +
                                                    sideName(o.given->side) + " knee, not a " +
                                                    sideName(o.side) + " one");
  }
  if (o.given && (o.pose || !o.require_upright)) {
    throw InputError::badSetting(Setting::CalibPose,
                                 "a given knee calibration has its pose already: not with a pose "
                                 "(calib_pose) or any pose");
  }
  if (o.pose && !(std::isfinite(o.pose->first) && std::isfinite(o.pose->second) &&
                  o.pose->first < o.pose->second)) {
    throw InputError::badSetting(Setting::CalibPose, "the pose must be START:END with START < END [s]");
  }
  if (!(o.min_rate_deg_s > 0.0)) throw InputError("min_rate_deg_s", 0, 0, "must be positive");
}

namespace {

/// The pose's relative orientation from the estimate where it has settled:
/// the first sample T after the pose whose largest 1-sigma is within twice
/// the median of those after the pose, and the gyros' rotations from the
/// pose's middle m to T (q_GSi(T) = q_GSi(m) D_i, so q_S1S2(m) = D_1
/// q_S1S2(T) D_2^*). With the biases of the still start the gyros drift by
/// well under a tenth of a degree over the few seconds between. Nothing
/// when there is no sigma or the estimate never settles within 30 s.
std::optional<std::pair<Quat, double>> carriedBackByGyros(const ImuTrial& trial,
                                                         const KneeCalibrationInput& in,
                                                         std::size_t p0, std::size_t p1) {
  const std::size_t n = trial.size();
  if (in.sigma_rel.size() != n || p1 >= n) return std::nullopt;
  std::vector<double> after;
  for (std::size_t k = p1; k < n; ++k) after.push_back(in.sigma_rel[k].maxCoeff());
  const double settled = 2.0 * median(after);
  const std::size_t m = (p0 + p1) / 2;
  const double dt = trial.dt();
  Quat d1 = Quat::Identity(), d2 = Quat::Identity();
  for (std::size_t k = m; k < n && trial.t[k] <= trial.t[p1 - 1] + 30.0; ++k) {
    if (k >= p1 && in.sigma_rel[k].maxCoeff() <= settled && in.q_S1S2[k].coeffs().allFinite()) {
      return std::make_pair((d1 * in.q_S1S2[k] * d2.conjugate()).normalized(), trial.t[k]);
    }
    if (k + 1 >= n) break;
    // The estimators' own step (integrate.hpp), sample k to k + 1.
    const auto i = static_cast<Eigen::Index>(k);
    d1 = (d1 * quatExp(stepRotation(trial.gyr1.col(i) - in.gyr_bias1,
                                    trial.gyr1.col(i + 1) - in.gyr_bias1, dt))).normalized();
    d2 = (d2 * quatExp(stepRotation(trial.gyr2.col(i) - in.gyr_bias2,
                                    trial.gyr2.col(i + 1) - in.gyr_bias2, dt))).normalized();
  }
  return std::nullopt;
}

}  // namespace

KneeCalibration calibrateKnee(const ImuTrial& trial, const KneeCalibrationInput& in,
                              const KneeCalibrationOptions& o) {
  checkKneeCalibrationOptions(o);
  if (o.given) return *o.given;
  const std::size_t n = trial.size();
  if (in.q_S1S2.size() != n) {
    throw EstimationError("knee calibration: " + std::to_string(in.q_S1S2.size()) +
                          " orientations for " + std::to_string(n) + " samples");
  }
  KneeCalibration c;
  c.side = o.side;
  c.upright_required = o.require_upright;
  // The pose window.
  std::size_t p0 = 0, p1 = 0;
  if (o.pose) {
    std::tie(p0, p1) = poseSamples(trial, o);
    c.pose_source = "given";
  } else {
    const auto still = initialStill(trial, o.still_s);
    if (!still || still->period.end - still->period.begin < 10) {
      throw EstimationError(
          "knee calibration: no still start to serve as the standing pose (calib_pose START:END)",
          Setting::CalibPose);
    }
    p0 = still->period.begin;
    p1 = still->period.end;
    c.pose_source = "still start";
  }
  c.pose_begin_s = trial.t[p0];
  c.pose_end_s = trial.t[p1 - 1];

  // Gravity in each sensor during the pose: the segments' long axes.
  Vec3 a1 = Vec3::Zero(), a2 = Vec3::Zero();
  double rate2 = 0.0;
  for (std::size_t k = p0; k < p1; ++k) {
    const auto i = static_cast<Eigen::Index>(k);
    a1 += trial.acc1.col(i);
    a2 += trial.acc2.col(i);
    rate2 += (trial.gyr1.col(i) - in.gyr_bias1).squaredNorm() +
             (trial.gyr2.col(i) - in.gyr_bias2).squaredNorm();
  }
  const double np = static_cast<double>(p1 - p0);
  const Vec3 z_F = (a1 / np - in.acc_bias1).normalized();
  const Vec3 z_T_gravity = (a2 / np - in.acc_bias2).normalized();
  c.pose_rate_deg_s = std::sqrt(rate2 / (2.0 * np)) * kDegPerRad;

  // The flexion axis: principal axis of the relative angular velocity.
  std::vector<Vec3> w_rel;
  std::vector<std::size_t> at;
  w_rel.reserve(n);
  const double min_rate = o.min_rate_deg_s * kRadPerDeg;
  for (std::size_t k = 0; k < n; ++k) {
    const auto i = static_cast<Eigen::Index>(k);
    const Vec3 w = in.q_S1S2[k] * Vec3(trial.gyr2.col(i) - in.gyr_bias2) -
                   Vec3(trial.gyr1.col(i) - in.gyr_bias1);
    if (w.allFinite() && w.norm() >= min_rate) {
      w_rel.push_back(w);
      at.push_back(k);
    }
  }
  c.axis_samples = w_rel.size();
  if (w_rel.size() < 50) {
    throw EstimationError("knee calibration: the knee barely moves (" +
                          std::to_string(w_rel.size()) + " samples turn faster than " +
                          fmt1(o.min_rate_deg_s) + " deg/s): its flexion axis cannot be found");
  }
  Mat3 M = Mat3::Zero(), M_a = Mat3::Zero(), M_b = Mat3::Zero(), M2 = Mat3::Zero();
  for (std::size_t s = 0; s < w_rel.size(); ++s) {
    const Mat3 ww = w_rel[s] * w_rel[s].transpose();
    M += ww;
    (s < w_rel.size() / 2 ? M_a : M_b) += ww;
    const Vec3 w2 = in.q_S1S2[at[s]].conjugate() * w_rel[s];
    M2 += w2 * w2.transpose();
  }
  const Principal pa = principalAxis(M);
  Vec3 j1 = pa.axis;
  c.axis_spread_deg =
      std::atan(std::sqrt(std::max(0.0, pa.eigenvalues[0] + pa.eigenvalues[1]) /
                          std::max(pa.eigenvalues[2], 1e-300))) *
      kDegPerRad;
  c.axis_excitation_deg_s =
      std::sqrt(pa.eigenvalues[2] / static_cast<double>(w_rel.size())) * kDegPerRad;
  c.axis_split_half_deg =
      angleBetweenAxesDeg(principalAxis(M_a).axis, principalAxis(M_b).axis);
  c.axis_tilt_deg = std::asin(std::min(1.0, std::abs(j1.dot(z_F)))) * kDegPerRad;
  Vec3 j2 = principalAxis(M2).axis;

  QuatMean pose_mean;
  for (std::size_t k = p0; k < p1; ++k) pose_mean.add(in.q_S1S2[k]);
  const Quat q_pose = pose_mean.mean();
  // j2's sign: along j1 carried into S2 (over the whole trial: the mean of
  // the carried axis, so a filter's start-up does not decide it).
  Vec3 j1_in_S2 = Vec3::Zero();
  for (std::size_t s = 0; s < at.size(); s += std::max<std::size_t>(1, at.size() / 2000)) {
    j1_in_S2 += in.q_S1S2[at[s]].conjugate() * j1;
  }
  if (j2.dot(j1_in_S2) < 0) j2 = -j2;
  // Where q_S1S2 in the pose is not to be trusted (a filter's start-up),
  // the same posture later on: still periods 10 s or more after the pose
  // whose gravity directions in both sensors are within 3 deg of the pose's.
  Quat q_carry = q_pose;
  bool carry = in.pose_orientation_reliable;
  c.tibia_frame = "carried through the pose";
  if (!carry) {
    QuatMean later;
    double first = 0, last = 0;
    for (const StillPeriod& sp : findStillPeriods(trial)) {
      if (sp.t_begin < c.pose_end_s + 10.0) continue;
      const StillStats st = stillStats(trial, sp.begin, sp.end);
      const Vec3 g1 = st.s1.acc_mean - in.acc_bias1, g2 = st.s2.acc_mean - in.acc_bias2;
      if (angleBetweenAxesDeg(g1, z_F) > 3.0 || angleBetweenAxesDeg(g2, z_T_gravity) > 3.0 ||
          g1.dot(z_F) < 0) {
        continue;
      }
      if (later.count == 0) first = sp.t_begin;
      for (std::size_t k = sp.begin; k < sp.end; ++k) later.add(in.q_S1S2[k]);
      last = sp.t_end;
    }
    if (later.count >= 50) {
      q_carry = later.mean();
      carry = true;
      c.tibia_frame = "carried through the pose's posture at " + fmt1(first) + "-" + fmt1(last) + " s";
    } else if (const auto back = carriedBackByGyros(trial, in, p0, p1)) {
      q_carry = back->first;
      carry = true;
      c.tibia_frame = "carried back by the gyros from " + fmt1(back->second) + " s";
    } else {
      c.tibia_frame = "gravity and axis in S2";
    }
  }
  auto build = [&](const Vec3& axis1, const Vec3& axis2) {
    c.q_S1F = Quat(femurFrame(z_F, axis1)).normalized();
    c.q_S2T = carry ? (q_carry.conjugate() * c.q_S1F).normalized()
                    : Quat(femurFrame(z_T_gravity, axis2)).normalized();
  };
  build(j1, j2);
  // The sign: the knee flexes from the pose (flexion mostly above 0).
  std::vector<double> flex;
  const std::size_t step = std::max<std::size_t>(1, n / 20000);
  for (std::size_t k = 0; k < n; k += step) flex.push_back(kneeAnglesDeg(in.q_S1S2[k], c)[0]);
  if (std::abs(quantile(flex, 0.05)) > std::abs(quantile(flex, 0.95))) {
    j1 = -j1;
    j2 = -j2;
    build(j1, j2);
  }
  c.j1_principal = j1;
  c.j2_principal = j2;
  c.j1 = c.q_S1F * Vec3::UnitY();
  c.j2 = c.q_S2T * Vec3::UnitY();

  // Is the pose an upright stand? The sensor-to-knee vectors point along
  // the segments: r1 down the thigh, r2 up the shank.
  const Vec3 r1_F = c.q_S1F.conjugate() * in.r1, r2_T = c.q_S2T.conjugate() * in.r2;
  c.thigh_vector_deg = sagittalAngleDeg(r1_F, -1.0);
  c.shank_vector_deg = sagittalAngleDeg(r2_T, 1.0);
  const double lim = 45.0;
  const bool r1_ok = std::hypot(r1_F.x(), r1_F.z()) >= 0.03;
  const bool r2_ok = std::hypot(r2_T.x(), r2_T.z()) >= 0.03;
  if ((r1_ok && c.thigh_vector_deg > lim) || (r2_ok && c.shank_vector_deg > lim)) {
    const std::string what =
        "knee calibration: the pose " + fmt1(c.pose_begin_s) + ":" + fmt1(c.pose_end_s) +
        " s is not an upright stand (the sensor-to-knee vector is " +
        fmt1(r1_ok && c.thigh_vector_deg > lim ? c.thigh_vector_deg : c.shank_vector_deg) +
        " deg from the " + (r1_ok && c.thigh_vector_deg > lim ? "thigh" : "shank") +
        "'s long axis; 45 at most)";
    if (o.require_upright) {
      throw EstimationError(what + ": give a standing window (calib_pose START:END)",
                            Setting::CalibPose);
    }
    c.warnings.push_back(what + "; taken as the zero pose as asked (any_pose)");
  }
  if (!r1_ok || !r2_ok) {
    c.warnings.push_back(
        "knee calibration: a sensor sits within 3 cm of the knee's axis; the pose could not be "
        "checked against the sensor-to-knee vectors");
  }
  if (c.pose_rate_deg_s > 10.0) {
    c.warnings.push_back("knee calibration: the sensors turn at " + fmt1(c.pose_rate_deg_s) +
                         " deg/s RMS in the pose; it should be still (calib_pose START:END)");
  }
  if (c.axis_tilt_deg > 20.0) {
    c.warnings.push_back("knee calibration: the flexion axis is " + fmt1(c.axis_tilt_deg) +
                         " deg from horizontal in the pose; is it an upright stand?");
  }
  if (c.axis_split_half_deg > 5.0) {
    c.warnings.push_back("knee calibration: the flexion axis from each half of the trial differs by " +
                         fmt1(c.axis_split_half_deg) + " deg; it is poorly determined");
  }
  const double long_axis_deg = angleBetweenAxesDeg(c.q_S2T * Vec3::UnitZ(), z_T_gravity);
  if (long_axis_deg > 5.0) {
    c.warnings.push_back("knee calibration: gravity in sensor 2 is " + fmt1(long_axis_deg) +
                         " deg from the tibia axis carried through the pose's orientation");
  }
  return c;
}

}  // namespace jointkin
