#include "jointkin/model/trial_check.hpp"

#include "jointkin/math/stats.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <limits>

#include "jointkin/error.hpp"

namespace jointkin {

namespace {

std::string num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

/// A given still start that holds motion: the first instant in samples
/// [0, end) where a gyro leaves its still value (the window's median) by
/// more than max(0.2 rad/s, 20 x its noise in the quietest 1-s block) for
/// 0.25 s in all, as (sensor, sample, |w - median|); sensor 0 when none.
/// Standing sway and hand tremor stay under 0.05 rad/s; walking, 1-5 rad/s.
struct StillMotion {
  int sensor = 0;
  std::size_t first = 0;
  double rate = 0.0;
};
StillMotion motionInStill(const ImuTrial& trial, std::size_t end) {
  StillMotion m;
  const std::size_t block = std::max<std::size_t>(5, static_cast<std::size_t>(trial.rate_hz));
  const auto min_count = static_cast<std::size_t>(std::ceil(0.25 * trial.rate_hz));
  if (end < 2 * block) return m;
  for (int s = 1; s <= 2; ++s) {
    const Eigen::Matrix3Xd& g = s == 1 ? trial.gyr1 : trial.gyr2;
    Vec3 med;
    for (int a = 0; a < 3; ++a) {
      std::vector<double> x(end);
      for (std::size_t k = 0; k < end; ++k) x[k] = g(a, static_cast<Eigen::Index>(k));
      med[a] = median(x);
    }
    double noise = std::numeric_limits<double>::infinity();
    for (std::size_t b = 0; b + block <= end; b += block) {
      Vec3 mean = Vec3::Zero(), sq = Vec3::Zero();
      for (std::size_t k = b; k < b + block; ++k) {
        const Vec3 w = g.col(static_cast<Eigen::Index>(k));
        mean += w;
        sq += w.cwiseProduct(w);
      }
      mean /= static_cast<double>(block);
      const Vec3 var = sq / static_cast<double>(block) - mean.cwiseProduct(mean);
      noise = std::min(noise, std::sqrt(std::max(0.0, var.maxCoeff())));
    }
    const double thr = std::max(0.2, 20.0 * noise);
    std::size_t count = 0, first = end;
    double peak = 0.0;
    for (std::size_t k = 0; k < end; ++k) {
      const double d = (g.col(static_cast<Eigen::Index>(k)) - med).norm();
      if (d > thr) {
        ++count;
        first = std::min(first, k);
        peak = std::max(peak, d);
      }
    }
    if (count >= min_count && (m.sensor == 0 || first < m.first)) m = {s, first, peak};
  }
  return m;
}

/// The robust sample-to-sample scale of a channel, never 0.
double stepScale(const std::vector<double>& x, bool gyro) {
  std::vector<double> d(x.size() - 1);
  for (std::size_t k = 1; k < x.size(); ++k) d[k - 1] = std::abs(x[k] - x[k - 1]);
  return std::max(1.4826 * median(d), gyro ? 1e-4 : 1e-3);
}

/// An isolated spike leaves both neighbours by more than this.
double spikeJump(double scale, bool gyro) { return std::max(30.0 * scale, gyro ? 20.0 : 200.0); }

/// Isolated spikes: one sample far from both neighbours, which agree.
std::vector<std::size_t> isolatedSpikes(const std::vector<double>& x, double jump) {
  std::vector<std::size_t> out;
  for (std::size_t k = 1; k + 1 < x.size(); ++k) {
    if (std::abs(x[k] - x[k - 1]) > jump && std::abs(x[k] - x[k + 1]) > jump &&
        std::abs(x[k + 1] - x[k - 1]) < 0.25 * jump) {
      out.push_back(k);
    }
  }
  return out;
}

}  // namespace

void checkSaturation(const TrialCheck& check) {
  const char* names[4] = {"sensor 1's accelerometer", "sensor 1's gyro", "sensor 2's accelerometer",
                          "sensor 2's gyro"};
  for (std::size_t b = 0; b < 4; ++b) {
    const double limit = b % 2 == 1 ? kMaxGyroSaturated : kMaxAccSaturated;
    const double f = check.saturated[b];
    if (f > limit) {
      throw EstimationError(std::string(names[b]) + " saturates on " + num(100.0 * f) +
                            " % of the samples (more than " + num(100.0 * limit) +
                            " %): the angles cannot be trusted; record with a larger range setting");
    }
  }
}

void repairSpikes(const ChannelSpikes& c, Eigen::Matrix3Xd& channel) {
  for (const std::size_t k : c.samples) {
    const auto i = static_cast<Eigen::Index>(k);
    // isolated: the neighbours are untouched (a second repair changes nothing)
    channel(c.axis, i) = 0.5 * (channel(c.axis, i - 1) + channel(c.axis, i + 1));
  }
}

std::optional<ImuTrial> withoutSpikes(const ImuTrial& trial, const TrialCheck& check) {
  std::optional<ImuTrial> out;
  for (const ChannelSpikes& c : check.spikes) {
    if (!out) out = trial;
    repairSpikes(c, c.block == 0 ? out->acc1 : c.block == 1 ? out->gyr1 : c.block == 2 ? out->acc2 : out->gyr2);
  }
  return out;
}

std::vector<std::string> sensorWarnings(const ImuTrial& trial, std::array<double, 4>* saturated,
                                        std::vector<ChannelSpikes>* spikes_found) {
  std::vector<std::string> w;
  const std::size_t n = trial.size();
  if (saturated) saturated->fill(0.0);
  if (spikes_found) spikes_found->clear();
  if (n < 5) return w;
  const Eigen::Matrix3Xd* blocks[4] = {&trial.acc1, &trial.gyr1, &trial.acc2, &trial.gyr2};
  const char* names[4] = {"acc1", "gyr1", "acc2", "gyr2"};
  for (int b = 0; b < 4; ++b) {
    const bool gyro = b % 2 == 1;
    std::vector<char> held_at(n, 0);  // a sample where some axis is saturated
    for (int a = 0; a < 3; ++a) {
      const std::string ch = std::string(names[b]) + "_" + "xyz"[a];
      const auto row = blocks[b]->row(a);
      const double lo = row.minCoeff(), hi = row.maxCoeff();
      if (lo == hi) {
        w.push_back(ch + " is constant (" + num(lo) +
                    ") over the whole trial: a dead or disconnected sensor?");
        continue;
      }
      std::vector<double> x(n);  // the row is strided: copied element-wise
      for (std::size_t k = 0; k < n; ++k) x[k] = row(static_cast<Eigen::Index>(k));
      const double med = median(x);
      const double s = stepScale(x, gyro);
      // Saturation: an extreme value held in runs of >= 3 samples, far from
      // the bulk of the signal (a quantised still signal repeats its extremes
      // too, but within a few steps of its median).
      for (const double ext : {hi, lo}) {
        if (std::abs(ext - med) < 10.0 * s) continue;
        std::size_t runs = 0, held = 0, first = n;
        std::vector<std::pair<std::size_t, std::size_t>> spans;
        for (std::size_t k = 0; k < n;) {
          std::size_t e = k;
          while (e < n && x[e] == ext) ++e;
          if (e - k >= 3) {
            ++runs;
            held += e - k;
            first = std::min(first, k);
            spans.emplace_back(k, e);
          }
          k = e > k ? e : k + 1;
        }
        if (runs >= 2) {
          for (const auto& [b0, e0] : spans) std::fill(held_at.begin() + static_cast<long>(b0), held_at.begin() + static_cast<long>(e0), 1);
          w.push_back(ch + " saturates at " + num(ext) + " (" + std::to_string(held) +
                      " samples in " + std::to_string(runs) + " runs, the first at t = " +
                      num(trial.t[first]) +
                      " s): angles there are unreliable; check the sensor's range setting");
        }
      }
      const double jump = spikeJump(s, gyro);
      std::vector<std::size_t> spikes = isolatedSpikes(x, jump);
      if (!spikes.empty()) {
        w.push_back(ch + ": " + std::to_string(spikes.size()) +
                    " isolated spike(s) (one sample away from both neighbours by more than " +
                    num(jump) + (gyro ? " rad/s" : " m/s^2") + "), the first at t = " +
                    num(trial.t[spikes.front()]) +
                    " s; the estimators replace each by the mean of its neighbours");
      }
      if (spikes_found && !spikes.empty()) spikes_found->push_back({b, a, std::move(spikes)});
    }
    if (saturated) {
      (*saturated)[static_cast<std::size_t>(b)] =
          static_cast<double>(std::count(held_at.begin(), held_at.end(), 1)) / static_cast<double>(n);
    }
  }
  if (trial.rate_hz < 20.0) {
    w.push_back("the sampling rate is low (" + num(trial.rate_hz) +
                " Hz): the link's angular-acceleration term needs >= 20 Hz, and the time "
                "column must be in seconds");
  }
  return w;
}

TrialCheck checkTrial(const ImuTrial& trial, double static_seconds, const TrialReadInfo& read_info,
                      const StillOptions& opt) {
  TrialCheck c;
  c.still_periods = findStillPeriods(trial, opt);
  c.initial = initialStill(trial, c.still_periods, static_seconds, opt);
  if (static_seconds > 0.0 && static_seconds < trial.duration() && c.initial) {  // (longer: refused by checkStillStart)
    const std::size_t end = c.initial->period.end;
    const StillMotion m = motionInStill(trial, end);
    if (m.sensor != 0) {
      throw InputError::badSetting(
          Setting::StaticSeconds,
          "static_s " + num(static_seconds) + " s holds motion: sensor " + std::to_string(m.sensor) +
              "'s gyro leaves its still value from t = " + num(trial.t[m.first]) + " s (by up to " +
              num(m.rate) + " rad/s), so its bias and noise would be wrong; give at most " +
              num(trial.t[m.first] - trial.t.front()) + " s, or leave it out (the still start is then detected)");
    }
  }
  c.warnings = unitWarnings(trial, c.initial);
  if (!c.initial) {
    c.warnings.push_back(
        "no still period at the start: gyro bias cannot be estimated (assumed 0) and noise "
        "levels fall back to defaults; give the still start's length if the start is still "
        "(static_s)");
  } else if (c.initial->period.duration() < 1.0) {
    char buf[160];
    std::snprintf(buf, sizeof buf,
                  "the initial still period is short (%.2f s): gyro bias and noise estimates "
                  "are rough",
                  c.initial->period.duration());
    c.warnings.emplace_back(buf);
  }
  for (auto& w : sensorWarnings(trial, &c.saturated, &c.spikes)) c.warnings.push_back(std::move(w));
  if (read_info.resampled_gaps > 0) {
    c.warnings.push_back(
        "resampled onto a uniform grid: " + std::to_string(read_info.resampled_gaps) +
        " time steps were outside the tolerance");
  }
  return c;
}

}  // namespace jointkin
