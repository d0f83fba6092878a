#include "jointkin/model/preprocess.hpp"

#include <algorithm>
#include <cmath>
#include <complex>
#include <cstdio>
#include <unsupported/Eigen/FFT>

#include "jointkin/error.hpp"
#include "jointkin/io/text_file.hpp"
#include "jointkin/profile.hpp"

namespace jointkin {

namespace {

/// Prefix sums of x and x^2 of the rows of m, for O(1) window mean/variance.
struct PrefixStats {
  Eigen::Matrix3Xd s, s2;
  explicit PrefixStats(const Eigen::Matrix3Xd& m) : s(3, m.cols() + 1), s2(3, m.cols() + 1) {
    s.col(0).setZero();
    s2.col(0).setZero();
    for (Eigen::Index i = 0; i < m.cols(); ++i) {
      s.col(i + 1) = s.col(i) + m.col(i);
      s2.col(i + 1) = s2.col(i) + m.col(i).cwiseAbs2();
    }
  }
  Vec3 mean(Eigen::Index a, Eigen::Index b) const {
    return (s.col(b) - s.col(a)) / static_cast<double>(b - a);
  }
  Vec3 stddev(Eigen::Index a, Eigen::Index b) const {
    const double n = static_cast<double>(b - a);
    const Vec3 m = mean(a, b);
    return ((s2.col(b) - s2.col(a)) / n - m.cwiseAbs2()).cwiseMax(0.0).cwiseSqrt();
  }
};

SensorStillStats sensorStats(const Eigen::Matrix3Xd& acc, const Eigen::Matrix3Xd& gyr,
                             std::size_t begin, std::size_t end) {
  SensorStillStats st;
  const auto b = static_cast<Eigen::Index>(begin);
  const auto n = static_cast<Eigen::Index>(end - begin);
  const auto g = gyr.middleCols(b, n);
  const auto a = acc.middleCols(b, n);
  st.gyr_bias = g.rowwise().mean();
  st.acc_mean = a.rowwise().mean();
  const double denom = std::max<double>(1.0, static_cast<double>(n - 1));
  st.gyr_noise_std = ((g.colwise() - st.gyr_bias).cwiseAbs2().rowwise().sum() / denom).cwiseSqrt();
  st.acc_noise_std = ((a.colwise() - st.acc_mean).cwiseAbs2().rowwise().sum() / denom).cwiseSqrt();
  st.acc_magnitude = st.acc_mean.norm();
  st.gyr_bias_se = st.gyr_noise_std / std::sqrt(static_cast<double>(std::max<Eigen::Index>(1, n)));
  // Batch means (the standard error of a correlated series' mean from the
  // spread of its blocks' means).
  constexpr Eigen::Index kBiasBatches = 5;
  const Eigen::Index len = n / kBiasBatches;
  if (len >= 2) {
    Eigen::Matrix<double, 3, kBiasBatches> m;
    for (Eigen::Index i = 0; i < kBiasBatches; ++i) {
      m.col(i) = g.middleCols(i * len, len).rowwise().mean();
    }
    const Vec3 mm = m.rowwise().mean();
    const Vec3 se = ((m.colwise() - mm).cwiseAbs2().rowwise().sum() /
                     static_cast<double>(kBiasBatches - 1) / static_cast<double>(kBiasBatches))
                        .cwiseSqrt();
    st.gyr_bias_se = st.gyr_bias_se.cwiseMax(se);
  }
  return st;
}

}  // namespace

std::vector<StillPeriod> findStillPeriods(const ImuTrial& trial, const StillOptions& opt) {
  const auto n = static_cast<Eigen::Index>(trial.size());
  const Eigen::Index w = std::max<Eigen::Index>(5, std::lround(opt.window_s * trial.rate_hz));
  std::vector<StillPeriod> out;
  if (n < w) return out;
  const PrefixStats pa1(trial.acc1), pg1(trial.gyr1), pa2(trial.acc2), pg2(trial.gyr2);
  // still[k]: the window [k, k+w) is still; a sample is still when any
  // window containing it is.
  std::vector<char> sample_still(static_cast<std::size_t>(n), 0);
  Eigen::Index covered = 0;  // samples [0, covered) are already marked
  for (Eigen::Index k = 0; k + w <= n; ++k) {
    const bool still = pg1.stddev(k, k + w).maxCoeff() < opt.gyr_std_max &&
                       pg2.stddev(k, k + w).maxCoeff() < opt.gyr_std_max &&
                       pg1.mean(k, k + w).norm() < opt.gyr_mean_max &&
                       pg2.mean(k, k + w).norm() < opt.gyr_mean_max &&
                       pa1.stddev(k, k + w).maxCoeff() < opt.acc_std_max &&
                       pa2.stddev(k, k + w).maxCoeff() < opt.acc_std_max;
    if (still) {
      std::fill(sample_still.begin() + std::max(k, covered), sample_still.begin() + k + w, 1);
      covered = k + w;
    }
  }
  std::size_t i = 0;
  const auto un = static_cast<std::size_t>(n);
  while (i < un) {
    if (!sample_still[i]) {
      ++i;
      continue;
    }
    std::size_t j = i;
    while (j < un && sample_still[j]) ++j;
    StillPeriod p;
    p.begin = i;
    p.end = j;
    p.t_begin = trial.t[i];
    p.t_end = trial.t[j - 1] + trial.dt();
    if (p.duration() >= opt.min_duration_s) out.push_back(p);
    i = j;
  }
  return out;
}

StillStats stillStats(const ImuTrial& trial, std::size_t begin, std::size_t end) {
  StillStats st;
  st.period.begin = begin;
  st.period.end = end;
  st.period.t_begin = trial.t[begin];
  st.period.t_end = trial.t[end - 1] + trial.dt();
  st.s1 = sensorStats(trial.acc1, trial.gyr1, begin, end);
  st.s2 = sensorStats(trial.acc2, trial.gyr2, begin, end);
  return st;
}

std::optional<StillStats> initialStill(const ImuTrial& trial, double static_seconds,
                                       const StillOptions& opt) {
  if (static_seconds > 0.0 || trial.size() < 2) return initialStill(trial, {}, static_seconds, opt);
  return initialStill(trial, findStillPeriods(trial, opt), static_seconds, opt);
}

std::optional<StillStats> initialStill(const ImuTrial& trial,
                                       const std::vector<StillPeriod>& periods,
                                       double static_seconds, const StillOptions& opt) {
  if (trial.size() < 2) return std::nullopt;
  if (static_seconds > 0.0) {
    std::size_t end = 0;
    while (end < trial.size() && trial.t[end] < trial.t.front() + static_seconds - 1e-9) ++end;
    if (end < 2) return std::nullopt;
    return stillStats(trial, 0, end);
  }
  if (periods.empty() || periods.front().t_begin > trial.t.front() + opt.initial_start_max_s) {
    return std::nullopt;
  }
  // A detected period reaches up to a window into the first movement; leave
  // that window out of the statistics (but keep at least half the period).
  const StillPeriod& p = periods.front();
  const auto w = static_cast<std::size_t>(std::lround(opt.window_s * trial.rate_hz));
  const std::size_t len = p.end - p.begin;
  const std::size_t end = p.end - std::min(w, len / 2);
  StillStats st = stillStats(trial, p.begin, end);
  st.period = p;
  return st;
}

Eigen::Matrix3Xd angularAcceleration(const Eigen::Matrix3Xd& gyr, double dt) {
  const Eigen::Index n = gyr.cols();
  Eigen::Matrix3Xd dw(3, n);
  if (n < 2) {
    dw.setZero();
    return dw;
  }
  const double k5 = 1.0 / (12.0 * dt);
  for (Eigen::Index k = 2; k + 2 < n; ++k) {
    dw.col(k) =
        (gyr.col(k - 2) - 8.0 * gyr.col(k - 1) + 8.0 * gyr.col(k + 1) - gyr.col(k + 2)) * k5;
  }
  const double k3 = 0.5 / dt;
  if (n >= 3) {
    dw.col(1) = (gyr.col(2) - gyr.col(0)) * k3;
    dw.col(n - 2) = (gyr.col(n - 1) - gyr.col(n - 3)) * k3;
  }
  dw.col(0) = (gyr.col(1) - gyr.col(0)) / dt;
  dw.col(n - 1) = (gyr.col(n - 1) - gyr.col(n - 2)) / dt;
  return dw;
}

Eigen::Matrix3Xd angularAccelerationError(const Eigen::Matrix3Xd& gyr, double dt) {
  const Eigen::Index n = gyr.cols();
  Eigen::Matrix3Xd err = Eigen::Matrix3Xd::Zero(3, n);
  const double k5 = 1.0 / (12.0 * dt), k3 = 0.5 / dt;
  for (Eigen::Index k = 2; k + 2 < n; ++k) {
    const Vec3 d5 =
        (gyr.col(k - 2) - 8.0 * gyr.col(k - 1) + 8.0 * gyr.col(k + 1) - gyr.col(k + 2)) * k5;
    err.col(k) = d5 - (gyr.col(k + 1) - gyr.col(k - 1)) * k3;
  }
  return err;
}

double angularAccelerationNoiseGain(double cutoff_hz, double rate_hz) {
  // An impulse in the middle of a stretch long enough for the low-pass's
  // response to die out (a 2nd-order Butterworth decays by e within about
  // 1 / (pi sqrt(2) fc) seconds) on both sides, through the same steps as
  // prepareTrial.
  const double decay_samples = cutoff_hz > 0.0 ? rate_hz / cutoff_hz : 1.0;
  const auto half = static_cast<Eigen::Index>(std::ceil(std::min(20.0 * decay_samples, 1e5))) + 8;
  Eigen::Matrix3Xd x = Eigen::Matrix3Xd::Zero(3, 2 * half + 1);
  x(0, half) = 1.0;
  const Eigen::Matrix3Xd dw = angularAcceleration(lowpassZeroPhase(x, cutoff_hz, rate_hz), 1.0 / rate_hz);
  return dw.row(0).norm();
}

LowpassChoice chooseLowpass(const Eigen::Matrix3Xd& gyr, double rate_hz,
                            const std::optional<Vec3>& noise_std, std::size_t begin,
                            const DerivativeOptions& opt) {
  LowpassChoice c;
  if (opt.lowpass_hz == 0.0) {
    c.rule = "off";
    return c;
  }
  if (opt.lowpass_hz > 0.0) {
    // The given cut-off against the signal band the automatic rule finds.
    DerivativeOptions automatic = opt;
    automatic.lowpass_hz = -1.0;
    const LowpassChoice a = chooseLowpass(gyr, rate_hz, noise_std, begin, automatic);
    c.rule = "given";
    c.cutoff_hz = opt.lowpass_hz;
    c.band_edge_hz = a.band_edge_hz;
    c.noise_floor = a.noise_floor;
    // The zero-phase filter passes 99 % of the amplitude up to 0.4 x its
    // cut-off: below the band's edge it removes motion from dw (and K r).
    if (c.cutoff_hz < kMinCutoffOfBand * a.band_edge_hz) {
      throw InputError::badSetting(
          Setting::Lowpass,
          "lowpass " + shortNumber(c.cutoff_hz) + " Hz is far below the motion's band (to " +
              shortNumber(a.band_edge_hz) + " Hz): the angular acceleration would lose the motion "
              "and the link's lever term K r with it; leave it automatic, or give at least " +
              shortNumber(a.band_edge_hz) + " Hz");
    }
    if (c.cutoff_hz < a.band_edge_hz) {
      c.warning = "lowpass " + shortNumber(c.cutoff_hz) + " Hz is below the motion's band (to " +
                  shortNumber(a.band_edge_hz) +
                  " Hz): the angular acceleration loses some motion (the automatic cut-off would be " +
                  (a.cutoff_hz > 0.0 ? shortNumber(a.cutoff_hz) + " Hz" : std::string("none")) + ")";
    }
    return c;
  }
  c.rule = "auto";
  // Welch: Hann-windowed segments of >= 2 s (a power of two), half overlap.
  const auto n_all = static_cast<std::size_t>(gyr.cols());
  const std::size_t n = begin < n_all ? n_all - begin : 0;
  std::size_t L = 64;
  while (static_cast<double>(L) < 2.0 * rate_hz) L *= 2;
  if (n < L) {
    c.rule = "auto: too short for a spectrum, no low-pass";
    return c;
  }
  Eigen::FFT<double> fft;
  std::vector<double> psd(L / 2 + 1, 0.0), win(L), seg(L);
  double wsum2 = 0.0;
  for (std::size_t i = 0; i < L; ++i) {
    win[i] = 0.5 - 0.5 * std::cos(2.0 * kPi * static_cast<double>(i) / static_cast<double>(L));
    wsum2 += win[i] * win[i];
  }
  std::vector<std::complex<double>> spec;
  std::size_t segments = 0;
  for (std::size_t s0 = begin; s0 + L <= n_all; s0 += L / 2, ++segments) {
    for (int a = 0; a < 3; ++a) {
      double mean = 0.0;
      for (std::size_t i = 0; i < L; ++i) mean += gyr(a, static_cast<Eigen::Index>(s0 + i));
      mean /= static_cast<double>(L);
      for (std::size_t i = 0; i < L; ++i) {
        seg[i] = (gyr(a, static_cast<Eigen::Index>(s0 + i)) - mean) * win[i];
      }
      fft.fwd(spec, seg);
      for (std::size_t f = 0; f <= L / 2; ++f) {
        // One-sided density: 2 |X|^2 / (fs sum w^2), DC and Nyquist once.
        const double k = (f == 0 || f == L / 2) ? 1.0 : 2.0;
        psd[f] += k * std::norm(spec[f]) / (rate_hz * wsum2);
      }
    }
  }
  for (double& v : psd) v /= static_cast<double>(segments);
  const double df = rate_hz / static_cast<double>(L);
  if (noise_std) {
    c.noise_floor = 2.0 * noise_std->squaredNorm() / rate_hz;
  } else {
    c.noise_floor = *std::min_element(psd.begin() + static_cast<long>(psd.size() / 2), psd.end());
  }
  std::size_t edge = 0;
  for (std::size_t f = 1; f < psd.size(); ++f) {
    if (psd[f] > opt.snr * c.noise_floor) edge = f;
  }
  c.band_edge_hz = static_cast<double>(edge) * df;
  const double cut = std::max(opt.min_hz, opt.factor * c.band_edge_hz);
  if (cut >= 0.4 * rate_hz) {
    c.rule = "auto: signal up to the Nyquist band, no low-pass";
    return c;
  }
  c.cutoff_hz = cut;
  return c;
}

PreparedTrial prepareTrial(const ImuTrial& trial, const std::optional<StillStats>& still,
                           const DerivativeOptions& derivative) {
  const StageTimer timer("preprocess");
  PreparedTrial p;
  p.from_still = still.has_value();
  if (still) {
    p.gyr_bias1 = still->s1.gyr_bias;
    p.gyr_bias2 = still->s2.gyr_bias;
    p.gyr_noise1 = still->s1.gyr_noise_std.mean();
    p.gyr_noise2 = still->s2.gyr_noise_std.mean();
    p.gyr_bias_sigma1 = still->s1.gyr_bias_se.maxCoeff();
    p.gyr_bias_sigma2 = still->s2.gyr_bias_se.maxCoeff();
    p.acc_noise1 = still->s1.acc_noise_std.mean();
    p.acc_noise2 = still->s2.acc_noise_std.mean();
  } else {
    p.gyr_noise1 = p.gyr_noise2 = kDefaultGyrNoise;
    p.acc_noise1 = p.acc_noise2 = kDefaultAccNoise;
  }
  p.gyr1 = trial.gyr1.colwise() - p.gyr_bias1;
  p.gyr2 = trial.gyr2.colwise() - p.gyr_bias2;
  // The spectrum after the still start (its samples would only add floor).
  const std::size_t begin = still ? still->period.end : 0;
  std::optional<Vec3> noise1, noise2;
  if (still) {
    noise1 = still->s1.gyr_noise_std;
    noise2 = still->s2.gyr_noise_std;
  }
  p.lowpass1 = chooseLowpass(p.gyr1, trial.rate_hz, noise1, begin, derivative);
  p.lowpass2 = chooseLowpass(p.gyr2, trial.rate_hz, noise2, begin, derivative);
  const Eigen::Matrix3Xd w1 = lowpassZeroPhase(p.gyr1, p.lowpass1.cutoff_hz, trial.rate_hz);
  const Eigen::Matrix3Xd w2 = lowpassZeroPhase(p.gyr2, p.lowpass2.cutoff_hz, trial.rate_hz);
  p.dgyr1 = applySamplingKernel(angularAcceleration(w1, trial.dt()), derivative.acc1, trial.rate_hz);
  p.dgyr2 = applySamplingKernel(angularAcceleration(w2, trial.dt()), derivative.acc2, trial.rate_hz);
  p.dgyr_err1 = angularAccelerationError(w1, trial.dt());
  p.dgyr_err2 = angularAccelerationError(w2, trial.dt());
  return p;
}

Eigen::Matrix3Xd accelerometerRateInBand(const Eigen::Matrix3Xd& acc, double cutoff_hz,
                                         double rate_hz) {
  // A Hann-windowed sinc, 1 in the band and 0 beyond it with a transition
  // of about 4 / (2 M + 1) cycles per sample (4 Hz at 100 Hz): close to a
  // projection onto the band, so the lag's least-squares coefficient on it
  // is the lag (a Butterworth's gradual roll-off inside the motion's band,
  // zero-phase at 10 Hz, found 3.8 ms as 5.2 on a gait).
  const double c = std::min(cutoff_hz, 0.45 * rate_hz) / rate_hz;  // cycles per sample
  const Eigen::Index n = acc.cols();
  if (!(c > 0.0) || n < 3) return angularAcceleration(acc, 1.0 / rate_hz);
  const int M = static_cast<int>(std::ceil(5.0 / c));
  std::vector<double> w(static_cast<std::size_t>(2 * M + 1));
  double sum = 0.0;
  for (int m = -M; m <= M; ++m) {
    const double a = 2.0 * c * m;
    const double sinc = m == 0 ? 1.0 : std::sin(kPi * a) / (kPi * a);
    const double v = sinc * 0.5 * (1.0 + std::cos(kPi * m / (M + 1.0)));
    w[static_cast<std::size_t>(m + M)] = v;
    sum += v;
  }
  Eigen::Matrix3Xd lp(3, n);
  for (Eigen::Index k = 0; k < n; ++k) {
    Vec3 s = Vec3::Zero();
    for (int m = -M; m <= M; ++m) {
      s.noalias() += w[static_cast<std::size_t>(m + M)] * acc.col(std::clamp<Eigen::Index>(k + m, 0, n - 1));
    }
    lp.col(k) = s / sum;
  }
  return angularAcceleration(lp, 1.0 / rate_hz);
}

Eigen::Matrix3Xd lowpassZeroPhase(const Eigen::Matrix3Xd& x, double cutoff_hz, double rate_hz) {
  if (cutoff_hz <= 0.0 || x.cols() < 3) return x;
  // Bilinear-transform Butterworth biquad (2nd order).
  const double K = std::tan(kPi * std::min(cutoff_hz, 0.45 * rate_hz) / rate_hz);
  const double norm = 1.0 / (1.0 + std::sqrt(2.0) * K + K * K);
  const double b0 = K * K * norm, b1 = 2.0 * b0, b2 = b0;
  const double a1 = 2.0 * (K * K - 1.0) * norm, a2 = (1.0 - std::sqrt(2.0) * K + K * K) * norm;
  Eigen::Matrix3Xd y = x;
  auto pass = [&](auto index) {
    // Start in the steady state of the first sample, so edges do not ring.
    const Eigen::Index n = y.cols();
    Vec3 x1 = y.col(index(0)), x2 = x1, y1 = x1, y2 = x1;
    for (Eigen::Index k = 0; k < n; ++k) {
      const Vec3 xk = y.col(index(k));
      const Vec3 yk = b0 * xk + b1 * x1 + b2 * x2 - a1 * y1 - a2 * y2;
      x2 = x1;
      x1 = xk;
      y2 = y1;
      y1 = yk;
      y.col(index(k)) = yk;
    }
  };
  const Eigen::Index last = y.cols() - 1;
  pass([](Eigen::Index k) { return k; });
  pass([last](Eigen::Index k) { return last - k; });
  return y;
}

std::vector<std::string> unitWarnings(const ImuTrial& trial,
                                      const std::optional<StillStats>& still) {
  std::vector<std::string> w;
  char buf[256];
  // Gyroscope: human and robot motion stays below ~35 rad/s (2000 deg/s, the
  // largest common full-scale range); a 99th percentile above 15 rad/s means
  // the file is almost certainly in deg/s.
  for (int s = 1; s <= 2; ++s) {
    const Eigen::Matrix3Xd& g = s == 1 ? trial.gyr1 : trial.gyr2;
    std::vector<double> norms(static_cast<std::size_t>(g.cols()));
    for (Eigen::Index i = 0; i < g.cols(); ++i)
      norms[static_cast<std::size_t>(i)] = g.col(i).norm();
    if (norms.empty()) continue;
    const std::size_t k = norms.size() * 99 / 100;
    std::nth_element(norms.begin(), norms.begin() + static_cast<long>(k), norms.end());
    if (norms[k] > 15.0) {
      std::snprintf(buf, sizeof buf,
                    "gyr%d: 99th percentile of |rate| is %.1f, implausible in rad/s; "
                    "is the file in deg/s? (gyr_unit deg/s)",
                    s, norms[k]);
      w.emplace_back(buf);
    }
  }
  // Accelerometer: at rest it reads |g| = 9.81 m/s^2; ~1 means the file is in g.
  auto checkAcc = [&](int s, double mag) {
    if (mag > 0.5 && mag < 1.5) {
      std::snprintf(buf, sizeof buf,
                    "acc%d: magnitude at rest is %.3f, which looks like units of g "
                    "(acc_unit g)",
                    s, mag);
      w.emplace_back(buf);
    } else if (mag < 8.5 || mag > 11.0) {
      std::snprintf(buf, sizeof buf,
                    "acc%d: magnitude at rest is %.3f m/s^2, far from 9.81; check the "
                    "accelerometer unit (acc_unit m/s2|g) and calibration",
                    s, mag);
      w.emplace_back(buf);
    }
  };
  if (still) {
    checkAcc(1, still->s1.acc_magnitude);
    checkAcc(2, still->s2.acc_magnitude);
  } else if (trial.size() > 0) {
    // No still period: the mean specific force over the trial is close to g
    // for any bounded motion.
    checkAcc(1, trial.acc1.rowwise().mean().norm());
    checkAcc(2, trial.acc2.rowwise().mean().norm());
  }
  return w;
}

}  // namespace jointkin
