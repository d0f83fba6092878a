#include "jointkin/estimation/filter.hpp"

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <fmt/format.h>

#include "jointkin/error.hpp"
#include "jointkin/estimation/initial_alignment.hpp"
#include "jointkin/io/text_file.hpp"
#include "jointkin/log.hpp"

namespace jointkin {

Mat12 initialCovariance(const FilterOptions& o) { return initialChainCovariance(o, 2); }

JointOrientationFilter::JointOrientationFilter(const FilterOptions& options, double dt,
                                               const Quat& q_GS1, const Quat& q_GS2,
                                               const Mat12& P0, const Vec3& b1, const Vec3& b2)
    : f_(options, dt,
         {FilterLink{0, 1, options.link_sigma,
                     options.jacobian_lowpass ? jacobianLowpass(options.jacobian_lowpass1_hz,
                                                                options.jacobian_lowpass2_hz)
                                              : 0.0}},
         {options.gyr_noise1, options.gyr_noise2}, {q_GS1, q_GS2}, P0, {b1, b2}) {}

LockMonitor::LockMonitor(double dt, const LockOptions& options)
    : opt_(options), window_(std::max<std::size_t>(10, static_cast<std::size_t>(options.window_s / dt))) {}

std::optional<Mat3> LockMonitor::push(double nis, const Vec3& u1, const Vec3& u2) {
  pairs_.emplace_back(u1, u2);
  nis_.push_back(nis);
  nis_sum_ += nis;
  if (nis_.size() > window_) {
    nis_sum_ -= nis_.front();
    nis_.pop_front();
    pairs_.pop_front();
  }
  if (nis_.size() < window_) return std::nullopt;
  window_nis_ = nis_sum_ / static_cast<double>(nis_.size());
  if (opt_.nis_lost <= 0.0 || !(window_nis_ > opt_.nis_lost)) return std::nullopt;
  Mat3 B = Mat3::Zero();
  Vec3 m1 = Vec3::Zero(), m2 = Vec3::Zero();
  for (const auto& [a, b] : pairs_) {
    B += a * b.transpose();
    m1 += a;
    m2 += b;
  }
  double spread = 0.0;
  Mat3 C = kabschRotation(B, &spread);
  // One direction only (e.g. still): the tilt that maps the mean u2 onto u1.
  if (spread < 0.05) C = Quat::FromTwoVectors(m2, m1).toRotationMatrix();
  const double angle = Eigen::AngleAxisd(C).angle();
  pairs_.clear();
  nis_.clear();
  nis_sum_ = 0.0;
  if (angle < opt_.min_angle_deg * kRadPerDeg) return std::nullopt;
  ++relocks_;
  return C;
}

FilterRun runFilter(const LinkInputs& in, const FilterOptions& options, const Quat& q_GS1,
                    const Quat& q_GS2, const Mat12& P0, bool backward, const Vec3& b1,
                    const Vec3& b2) {
  const std::size_t n = in.size();
  FilterRun run;
  run.q_GS1.resize(n);
  run.q_GS2.resize(n);
  run.sigma_rel.resize(n);
  if (n == 0) return run;
  JointOrientationFilter f(options, in.dt, q_GS1, q_GS2, P0, b1, b2);
  LockMonitor lock(in.dt, lockOptions(options));
  double nis = 0.0;
  NisMedian median;
  for (std::size_t j = 0; j < n; ++j) {
    const std::size_t k = backward ? n - 1 - j : j;
    if (j > 0) {
      // Forward: the step (k-1 -> k) is dq[k]; backward: (k+1 -> k) undoes dq[k+1].
      if (backward) {
        f.predict(in.phi1[k + 1], in.phi2[k + 1], true);
      } else {
        f.predict(in.phi1[k], in.phi2[k]);
      }
    }
    const auto c = static_cast<Eigen::Index>(k);
    f.update(in.a1.col(c), in.a2.col(c));
    nis += f.lastNis();
    if (!backward) median.add(f.lastNis());  // (read of forward runs only: the seed's)
    const Vec3 a1 = in.a1.col(c), a2 = in.a2.col(c);
    if (auto C = lock.push(f.lastNis(), f.lastR1() * a1, f.lastR2() * a2)) {
      f.relock(*C);
      run.relock_samples.push_back(k);
    }
    run.q_GS1[k] = f.q_GS1();
    run.q_GS2[k] = f.q_GS2();
    run.sigma_rel[k] = f.relativeSigma();
  }
  run.mean_nis = nis / static_cast<double>(n);
  run.median_nis = median.median();
  run.bias_correction1 = f.biasCorrection1();
  run.bias_correction2 = f.biasCorrection2();
  run.final_covariance = f.covariance();
  run.downweighted = f.downweighted();
  return run;
}

void NisMedian::add(double nis) {
  if (!(nis == nis)) return;  // NaN: not counted
  const double x = std::log10(std::max(nis, 1e-300)) - kLowDecade;
  const int i = std::clamp(static_cast<int>(std::floor(x * kPerDecade)), 0,
                           static_cast<int>(bins_.size()) - 1);
  ++bins_[static_cast<std::size_t>(i)];
  ++n_;
}

double NisMedian::median() const {
  if (n_ == 0) return 0.0;
  const std::uint64_t half = (n_ + 1) / 2;
  std::uint64_t seen = 0;
  for (std::size_t i = 0; i < bins_.size(); ++i) {
    seen += bins_[i];
    if (seen >= half) {
      // The bin's geometric middle.
      return std::pow(10.0, kLowDecade + (static_cast<double>(i) + 0.5) / kPerDecade);
    }
  }
  return std::pow(10.0, kLowDecade + kDecades);
}

std::string checkLinkConsistency(double median_nis, const std::string& who, bool given,
                                 std::size_t relocks, double span_s) {
  const bool relocking = relocks >= 3 && static_cast<double>(relocks) * kMaxRelockInterval >= span_s;
  logger().info("{}'s median NIS {:.3g}, {} re-locks in {} s", who, median_nis, relocks,
                shortNumber(span_s));
  if (!(median_nis > kMaxMedianNis) && !(relocking && median_nis > kMaxMedianNisRelocking)) {
    if (!(median_nis > kMaxMedianNisRelocking)) return "";
    return fmt::format(
        "{}'s link innovations are typically {:.0f} times their expected size (median NIS {:.3g}; "
        "at most 3 on valid trials): the angles may be off by degrees; an accelerometer lagging "
        "its gyro (acc_lag_s: compensated offline only), soft tissue or a loose strap, or a joint "
        "centre that moves?",
        who, std::sqrt(median_nis / 3.0), median_nis);
  }
  const std::string allowed =
      median_nis > kMaxMedianNis
          ? fmt::format("{:.0f} allowed", kMaxMedianNis)
          : fmt::format("{:.0f} allowed where the filter keeps losing its lock, as here: {} times in "
                        "{} s",
                        kMaxMedianNisRelocking, relocks, shortNumber(span_s));
  throw EstimationError(
      fmt::format("the link does not fit the data anywhere in the trial: {}'s link innovations "
                  "are typically {:.0f} times their expected size (median NIS {:.3g}; about 3 "
                  "where the model fits, at most 3 on valid trials, {}); {}a gyro "
                  "read in the wrong unit (gyr_unit), a wrong sampling rate, accelerometer and "
                  "gyro columns of different sensors, or sensors not on two segments of one "
                  "joint?",
                  who, std::sqrt(median_nis / 3.0), median_nis, allowed,
                  given ? "a given r or biases the data contradict (r1,r2), " : ""),
      Setting::GyrUnit);
}

}  // namespace jointkin
