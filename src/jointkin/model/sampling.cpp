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

/// Per grid sample k (1 .. n-2) whether the `order`-th difference there
/// (1: x[k+1] - x[k], hold; 2: x[k+1] - 2 x[k] + x[k-1], linear) vanishes
/// to the channel's digits, and whether the channel moves there; entries 0
/// and n-1 are "not vanishing, not moving".
struct Differences {
  std::vector<char> vanishes, moving;
};

Differences differences(const Eigen::Matrix3Xd& x, int order) {
  const Eigen::Index n = x.cols();
  const double q = quantum(x);
  Differences d;
  d.vanishes.assign(static_cast<std::size_t>(std::max<Eigen::Index>(n, 0)), 0);
  d.moving.assign(d.vanishes.size(), 0);
  for (Eigen::Index k = 1; k + 1 < n; ++k) {
    double scale = 0.0, change = 0.0, diff = 0.0;
    for (int a = 0; a < 3; ++a) {
      scale = std::max({scale, std::abs(x(a, k - 1)), std::abs(x(a, k)), std::abs(x(a, k + 1))});
      change = std::max(change, std::abs(x(a, k + 1) - x(a, k - 1)));
      const double da = order == 1 ? x(a, k + 1) - x(a, k)
                                   : x(a, k + 1) - 2.0 * x(a, k) + x(a, k - 1);
      diff = std::max(diff, std::abs(da));
    }
    // Rounding to the printed digits moves a difference by at most 2 q.
    const double tol = 2.5 * q + 1e-9 * scale;
    const auto i = static_cast<std::size_t>(k);
    d.vanishes[i] = diff <= tol;
    d.moving[i] = change > 20.0 * tol;
  }
  return d;
}

/// The runs of non-vanishing `order`-th differences (1: hold, 2: linear)
/// among the moving samples: the native instants. Fills the flat
/// fraction, returns the estimated native rate or 0 when the runs are not
/// regular.
double nativeRate(const Eigen::Matrix3Xd& x, double rate_hz, int order, double* flat_fraction) {
  const Eigen::Index n = x.cols();
  const Differences d = differences(x, order);
  std::vector<Eigen::Index> starts;
  std::size_t moving = 0, flat = 0;
  bool in_run = false;
  for (Eigen::Index k = 1; k + 1 < n; ++k) {
    const auto i = static_cast<std::size_t>(k);
    const bool vanishes = d.vanishes[i] != 0;
    if (d.moving[i]) {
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
  // (A channel interpolated again no longer carries the kernel.)
  if (!c.resampled() || !(c.native_hz > 0.0) || c.knots > 0) return x;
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

namespace {

/// One native sample recovered from the grid: its instant in grid samples
/// (k = 0 at the first) and its value.
struct Knot {
  double tau;
  Eigen::Vector3d y;
};

/// Linear interpolation: the grid samples between two kinks lie on one
/// line. A kink on a grid sample (only its second difference non-zero) is
/// that sample; a kink between two (both theirs non-zero) is where the
/// lines on either side meet (the least-squares meeting point of two 3-D
/// lines through one parameter, the time). Longer runs of non-zero
/// differences (two kinks within two samples, or noise) give no knot.
std::vector<Knot> linearKnots(const Eigen::Matrix3Xd& x, std::size_t* unclear) {
  const Differences d = differences(x, 2);
  const auto n = static_cast<Eigen::Index>(x.cols());
  struct Zone {
    Eigen::Index a, b;
  };
  std::vector<Zone> zones;
  for (Eigen::Index k = 1; k + 1 < n; ++k) {
    if (d.vanishes[static_cast<std::size_t>(k)]) continue;
    if (!zones.empty() && zones.back().b == k - 1) {
      zones.back().b = k;
    } else {
      zones.push_back({k, k});
    }
  }
  // The line through the samples [p, q] (all on it): value at p and slope
  // per grid sample, by least squares (rounding spreads the samples a hair).
  const auto line = [&](Eigen::Index p, Eigen::Index q) {
    const double tm = 0.5 * static_cast<double>(q - p);
    Eigen::Vector3d mean = x.middleCols(p, q - p + 1).rowwise().mean();
    Eigen::Vector3d sxy = Eigen::Vector3d::Zero();
    double sxx = 0.0;
    for (Eigen::Index k = p; k <= q; ++k) {
      const double u = static_cast<double>(k - p) - tm;
      sxy += u * (x.col(k) - mean);
      sxx += u * u;
    }
    const Eigen::Vector3d slope = sxx > 0.0 ? Eigen::Vector3d(sxy / sxx) : Eigen::Vector3d::Zero();
    return std::pair<Eigen::Vector3d, Eigen::Vector3d>{mean - tm * slope, slope};
  };
  std::vector<Knot> knots;
  *unclear = 0;
  for (std::size_t i = 1; i + 1 < zones.size(); ++i) {
    const Zone& z = zones[i];
    if (z.a == z.b) {
      knots.push_back({static_cast<double>(z.a), x.col(z.a)});
      continue;
    }
    if (z.b != z.a + 1) {
      ++*unclear;
      continue;
    }
    // Left piece [previous zone's end, a], right piece [b, next zone's start].
    const auto [pl, vl] = line(zones[i - 1].b, z.a);
    const auto [pr, vr] = line(z.b, zones[i + 1].a);
    const double tl = static_cast<double>(zones[i - 1].b), tr = static_cast<double>(z.b);
    // L(t) - R(t) = c + dv t
    const Eigen::Vector3d dv = vl - vr;
    const Eigen::Vector3d c = pl - vl * tl - pr + vr * tr;
    const double dd = dv.squaredNorm();
    double t = 0.5 * static_cast<double>(z.a + z.b);
    if (dd > 0.0) t = std::clamp(-c.dot(dv) / dd, static_cast<double>(z.a), static_cast<double>(z.b));
    knots.push_back({t, 0.5 * (pl + vl * (t - tl) + pr + vr * (t - tr))});
  }
  return knots;
}

/// Sample-and-hold: each non-zero first difference between k and k+1 is a
/// native sample (the value held from k+1), taken at k + 1/2 (its instant
/// lies somewhere in between).
std::vector<Knot> holdKnots(const Eigen::Matrix3Xd& x) {
  const Differences d = differences(x, 1);
  std::vector<Knot> knots;
  for (Eigen::Index k = 1; k + 1 < x.cols(); ++k) {
    if (!d.vanishes[static_cast<std::size_t>(k)]) {
      knots.push_back({static_cast<double>(k) + 0.5, x.col(k + 1)});
    }
  }
  return knots;
}

/// A cubic through knots[b, e) (increasing tau) at the increasing times
/// ts (within the knots' span): a natural cubic spline (spline), or the
/// piecewise cubic Hermite whose slope at each knot is that of the parabola
/// through it and its two neighbours (Bessel's; one-sided at the ends).
std::vector<Eigen::Vector3d> cubicAt(const std::vector<Knot>& knots, std::size_t b, std::size_t e,
                                     const std::vector<double>& ts, bool spline) {
  const std::size_t m = e - b;
  const auto K = [&](std::size_t j) -> const Knot& { return knots[b + j]; };
  std::vector<double> h(m - 1);
  for (std::size_t j = 0; j + 1 < m; ++j) h[j] = K(j + 1).tau - K(j).tau;
  // spline: second derivatives M (natural ends M = 0) from the tridiagonal
  // h_{j-1} M_{j-1} + 2 (h_{j-1} + h_j) M_j + h_j M_{j+1} = 6 (slope_j - slope_{j-1}),
  // by the Thomas algorithm. Bessel: first derivatives D.
  std::vector<Eigen::Vector3d> M(m, Eigen::Vector3d::Zero()), D(m, Eigen::Vector3d::Zero());
  if (spline) {
    std::vector<double> cp(m, 0.0);
    std::vector<Eigen::Vector3d> dp(m, Eigen::Vector3d::Zero());
    for (std::size_t j = 1; j + 1 < m; ++j) {
      const double denom = 2.0 * (h[j - 1] + h[j]) - h[j - 1] * cp[j - 1];
      cp[j] = h[j] / denom;
      dp[j] = (6.0 * ((K(j + 1).y - K(j).y) / h[j] - (K(j).y - K(j - 1).y) / h[j - 1]) -
               h[j - 1] * dp[j - 1]) / denom;
    }
    for (std::size_t j = m - 1; j-- > 1;) M[j] = dp[j] - cp[j] * M[j + 1];
  } else {
    for (std::size_t j = 0; j < m; ++j) {
      if (j == 0 || j + 1 == m) {
        const std::size_t i = j == 0 ? 0 : m - 2;
        D[j] = (K(i + 1).y - K(i).y) / h[i];
      } else {
        D[j] = ((K(j + 1).y - K(j).y) / h[j] * h[j - 1] + (K(j).y - K(j - 1).y) / h[j - 1] * h[j]) /
               (h[j - 1] + h[j]);
      }
    }
  }
  std::vector<Eigen::Vector3d> out;
  out.reserve(ts.size());
  std::size_t j = 0;
  for (const double t : ts) {
    while (j + 2 < m && K(j + 1).tau < t) ++j;
    const double hj = h[j];
    const double u = (t - K(j).tau) / hj, w = 1.0 - u;
    if (spline) {
      out.push_back(w * K(j).y + u * K(j + 1).y +
                    ((w * w * w - w) * M[j] + (u * u * u - u) * M[j + 1]) * (hj * hj / 6.0));
    } else {
      out.push_back((1 + 2 * u) * w * w * K(j).y + u * w * w * hj * D[j] +
                    u * u * (3 - 2 * u) * K(j + 1).y - u * u * w * hj * D[j + 1]);
    }
  }
  return out;
}

/// Whether the spline predicts held-out native samples better than the
/// Bessel cubic: every other knot from the rest, both ways, summed squares.
/// The spline is the closer on a band well inside the native Nyquist;
/// where the native samples carry content near or above it (impacts,
/// aliased), it rings across many intervals, and the Bessel cubic, whose
/// slopes come from each knot's neighbours only, is the closer.
bool splinePredictsBetter(const std::vector<Knot>& knots) {
  double err[2] = {0.0, 0.0};
  for (std::size_t parity = 0; parity < 2; ++parity) {
    std::vector<Knot> half;
    for (std::size_t j = parity; j < knots.size(); j += 2) half.push_back(knots[j]);
    if (half.size() < 4) return true;
    std::vector<double> ts;
    std::vector<const Knot*> held;
    for (std::size_t j = 1 - parity; j < knots.size(); j += 2) {
      if (knots[j].tau > half.front().tau && knots[j].tau < half.back().tau) {
        ts.push_back(knots[j].tau);
        held.push_back(&knots[j]);
      }
    }
    for (int which = 0; which < 2; ++which) {
      const std::vector<Eigen::Vector3d> v = cubicAt(half, 0, half.size(), ts, which == 0);
      for (std::size_t i = 0; i < v.size(); ++i) err[which] += (v[i] - held[i]->y).squaredNorm();
    }
  }
  return err[0] <= err[1];
}

}  // namespace

Eigen::Matrix3Xd reinterpolate(const Eigen::Matrix3Xd& x, ChannelSampling& c) {
  c.knots = 0;
  c.interpolant.clear();
  if (!c.resampled()) return x;
  std::size_t unclear = 0;
  const std::vector<Knot> knots = c.kind == "linear" ? linearKnots(x, &unclear) : holdKnots(x);
  // Too few native samples told apart, or too many unclear: left as it is.
  if (knots.size() < 20 || unclear * 20 > knots.size()) return x;
  std::vector<double> gaps;
  for (std::size_t j = 1; j < knots.size(); ++j) gaps.push_back(knots[j].tau - knots[j - 1].tau);
  std::nth_element(gaps.begin(), gaps.begin() + static_cast<long>(gaps.size() / 2), gaps.end());
  const double med = gaps[gaps.size() / 2];
  // (Long gaps, below, make no difference to the choice.)
  const bool spline = splinePredictsBetter(knots);
  Eigen::Matrix3Xd out = x;
  // Runs of regularly spaced knots; across a longer gap (a still stretch
  // whose samples repeat, an unclear kink) the channel stays as it was.
  std::size_t b = 0, used = 0;
  for (std::size_t j = 1; j <= knots.size(); ++j) {
    if (j == knots.size() || knots[j].tau - knots[j - 1].tau > 1.6 * med) {
      if (j - b >= 4) {
        std::vector<double> ts;
        const auto k0 = static_cast<Eigen::Index>(std::ceil(knots[b].tau));
        const auto k1 = std::min<Eigen::Index>(static_cast<Eigen::Index>(std::floor(knots[j - 1].tau)), out.cols() - 1);
        for (Eigen::Index k = std::max<Eigen::Index>(k0, 0); k <= k1; ++k) ts.push_back(static_cast<double>(k));
        const std::vector<Eigen::Vector3d> v = cubicAt(knots, b, j, ts, spline);
        for (std::size_t i = 0; i < ts.size(); ++i) out.col(static_cast<Eigen::Index>(ts[i])) = v[i];
        used += j - b;
      }
      b = j;
    }
  }
  c.knots = used;
  if (used > 0) c.interpolant = spline ? "spline" : "bessel";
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

ImuTrial reinterpolate(const ImuTrial& trial, TrialSampling& s) {
  ImuTrial out = trial;
  const auto one = [](Eigen::Matrix3Xd& x, ChannelSampling& c) {
    x = reinterpolate(x, c);
  };
  one(out.acc1, s.sensor1.acc);
  one(out.gyr1, s.sensor1.gyr);
  one(out.acc2, s.sensor2.acc);
  one(out.gyr2, s.sensor2.gyr);
  return out;
}

ShiftKernel shiftKernel(double shift, double cutoff) {
  ShiftKernel k;
  const double f = std::floor(shift);
  k.base = static_cast<int>(f);
  const double u = shift - f;
  double sum = 0.0;
  for (int m = 0; m < 2 * kShiftKernelHalf + 2; ++m) {
    const double x = static_cast<double>(m - kShiftKernelHalf) - u;
    const double a = 2.0 * cutoff * x;
    const double sinc = std::abs(a) < 1e-12 ? 1.0 : std::sin(M_PI * a) / (M_PI * a);
    const double hann = 0.5 * (1.0 + std::cos(M_PI * x / (kShiftKernelHalf + 1.0)));
    k.w[static_cast<std::size_t>(m)] = sinc * hann;
    sum += sinc * hann;
  }
  for (double& v : k.w) v /= sum;
  return k;
}

ImuTrial shiftAccelerometers(const ImuTrial& trial, double lag1_s, double lag2_s) {
  // Linear interpolation's delay is not the shift above low frequencies:
  // 6 / 14 ms compensated so left a 0.13 deg error where the band-limited
  // kernel leaves 0.04, as without the lag (simulate gait --vary --seed 3
  // --duration 120 --acc-lag 6,14: 0.058 without).
  constexpr double kCutoff = 0.4;
  ImuTrial out = trial;
  const Eigen::Index n = static_cast<Eigen::Index>(trial.size());
  const auto shift = [&](const Eigen::Matrix3Xd& y, double lag, Eigen::Matrix3Xd& into) {
    if (lag == 0.0 || n < 2) return;
    const ShiftKernel k = shiftKernel(lag * trial.rate_hz, kCutoff);
    for (Eigen::Index c = 0; c < n; ++c) {
      into.col(c) = k.apply([&](int o) { return y.col(std::clamp<Eigen::Index>(c + o, 0, n - 1)); });
    }
  };
  shift(trial.acc1, lag1_s, out.acc1);
  shift(trial.acc2, lag2_s, out.acc2);
  return out;
}

}  // namespace jointkin
