#include "jointkin/model/sampling.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace jointkin {

namespace {

/// The channel's apparent quantum: the smallest non-zero step between
/// consecutive samples over the axes (printed digits or an ADC's LSB).
double quantum(const Eigen::Matrix3Xd& x) {
  double q = std::numeric_limits<double>::infinity();
  for (Eigen::Index k = 1; k < x.cols(); ++k) {
    for (int a = 0; a < 3; ++a) {
      const double d = std::abs(x(a, k) - x(a, k - 1));
      if (d > 0.0 && d < q) q = d;
    }
  }
  return std::isfinite(q) ? q : 0.0;
}

/// The runs of non-vanishing `order`-th differences (1: hold, 2: linear)
/// among the moving samples: the native instants. Fills the flat
/// fraction, returns the estimated native rate or 0 when the runs are not
/// regular.
double nativeRate(const Eigen::Matrix3Xd& x, double rate_hz, int order, double* flat_fraction) {
  const Eigen::Index n = x.cols();
  const double q = quantum(x);
  std::vector<Eigen::Index> starts;
  std::size_t moving = 0, flat = 0;
  bool in_run = false;
  for (Eigen::Index k = 1; k + 1 < n; ++k) {
    double scale = 0.0, change = 0.0, d = 0.0;
    for (int a = 0; a < 3; ++a) {
      scale = std::max({scale, std::abs(x(a, k - 1)), std::abs(x(a, k)), std::abs(x(a, k + 1))});
      change = std::max(change, std::abs(x(a, k + 1) - x(a, k - 1)));
      const double da = order == 1 ? x(a, k + 1) - x(a, k)
                                   : x(a, k + 1) - 2.0 * x(a, k) + x(a, k - 1);
      d = std::max(d, std::abs(da));
    }
    // Rounding to the printed digits moves a difference by at most 2 q.
    const double tol = 2.5 * q + 1e-9 * scale;
    const bool vanishes = d <= tol;
    if (change > 20.0 * tol) {
      ++moving;
      if (vanishes) ++flat;
    }
    if (!vanishes && !in_run) starts.push_back(k);
    in_run = !vanishes;
  }
  *flat_fraction = moving > 0 ? static_cast<double>(flat) / static_cast<double>(moving) : 0.0;
  if (moving < 50 || *flat_fraction < 0.3 || starts.size() < 20) return 0.0;
  std::vector<double> gap(starts.size() - 1);
  for (std::size_t i = 1; i < starts.size(); ++i) gap[i - 1] = static_cast<double>(starts[i] - starts[i - 1]);
  // Still stretches interrupt the runs: the regular spacing is the median's.
  std::vector<double> sorted = gap;
  std::nth_element(sorted.begin(), sorted.begin() + static_cast<long>(sorted.size() / 2), sorted.end());
  const double med = sorted[sorted.size() / 2];
  double sum = 0.0, ss = 0.0;
  std::size_t m = 0;
  for (double g : gap) {
    if (g > 2.0 * med + 2.0) continue;  // a still stretch, not a native interval
    sum += g;
    ss += g * g;
    ++m;
  }
  if (m < 20) return 0.0;
  const double mean = sum / static_cast<double>(m);
  const double sd = std::sqrt(std::max(0.0, ss / static_cast<double>(m) - mean * mean));
  if (sd > 1.5 || mean < 1.0 / 0.9) return 0.0;
  return rate_hz / mean;
}

/// A zero-phase FIR on the grid: the triangle of half-width rate/f
/// samples (linear interpolation from f), or the causal box of rate/f
/// samples (sample-and-hold from f); weights normalised to 1.
}  // namespace

Eigen::Matrix3Xd applySamplingKernel(const Eigen::Matrix3Xd& x, const ChannelSampling& c,
                                     double rate_hz) {
  if (!c.resampled() || !(c.native_hz > 0.0)) return x;
  const double w = rate_hz / c.native_hz;  // native interval in grid samples
  std::vector<double> kernel;
  Eigen::Index first = 0;  // offset of kernel[0]
  if (c.kind == "linear") {
    const auto h = static_cast<Eigen::Index>(std::floor(w));
    for (Eigen::Index m = -h; m <= h; ++m) {
      kernel.push_back(std::max(0.0, 1.0 - std::abs(static_cast<double>(m)) / w));
    }
    first = -h;
  } else {
    const auto L = std::max<Eigen::Index>(1, static_cast<Eigen::Index>(std::lround(w)));
    kernel.assign(static_cast<std::size_t>(L), 1.0);
    first = -(L - 1);
  }
  double total = 0.0;
  for (double v : kernel) total += v;
  for (double& v : kernel) v /= total;
  const Eigen::Index n = x.cols();
  Eigen::Matrix3Xd out(3, n);
  for (Eigen::Index k = 0; k < n; ++k) {
    Eigen::Vector3d s = Eigen::Vector3d::Zero();
    for (std::size_t i = 0; i < kernel.size(); ++i) {
      const Eigen::Index j = std::clamp<Eigen::Index>(k + first + static_cast<Eigen::Index>(i), 0, n - 1);
      s += kernel[i] * x.col(j);
    }
    out.col(k) = s;
  }
  return out;
}

ChannelSampling detectSampling(const Eigen::Matrix3Xd& x, double rate_hz) {
  ChannelSampling c;
  if (x.cols() < 100 || !(rate_hz > 0.0)) return c;
  double flat_hold = 0.0, flat_linear = 0.0;
  const double hold = nativeRate(x, rate_hz, 1, &flat_hold);
  if (hold > 0.0) {
    c.kind = "hold";
    c.native_hz = hold;
    c.flat_fraction = flat_hold;
    return c;
  }
  const double linear = nativeRate(x, rate_hz, 2, &flat_linear);
  c.flat_fraction = flat_linear;
  if (linear > 0.0) {
    c.kind = "linear";
    c.native_hz = linear;
  }
  return c;
}

TrialSampling detectSampling(const ImuTrial& trial) {
  TrialSampling s;
  s.sensor1.acc = detectSampling(trial.acc1, trial.rate_hz);
  s.sensor1.gyr = detectSampling(trial.gyr1, trial.rate_hz);
  s.sensor2.acc = detectSampling(trial.acc2, trial.rate_hz);
  s.sensor2.gyr = detectSampling(trial.gyr2, trial.rate_hz);
  return s;
}

ImuTrial shiftAccelerometers(const ImuTrial& trial, double lag1_s, double lag2_s) {
  ImuTrial out = trial;
  const Eigen::Index n = static_cast<Eigen::Index>(trial.size());
  const auto shift = [&](const Eigen::Matrix3Xd& y, double lag, Eigen::Matrix3Xd& into) {
    if (lag == 0.0 || n < 2) return;
    const double p = lag * trial.rate_hz;  // samples
    const double f = std::floor(p);
    const double u = p - f;
    const auto o = static_cast<Eigen::Index>(f);
    for (Eigen::Index k = 0; k < n; ++k) {
      const Eigen::Index a = std::clamp<Eigen::Index>(k + o, 0, n - 1);
      const Eigen::Index b = std::clamp<Eigen::Index>(k + o + 1, 0, n - 1);
      into.col(k) = (1.0 - u) * y.col(a) + u * y.col(b);
    }
  };
  shift(trial.acc1, lag1_s, out.acc1);
  shift(trial.acc2, lag2_s, out.acc2);
  return out;
}

}  // namespace jointkin
