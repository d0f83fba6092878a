#include "jointkin/model/trial_check.hpp"

#include "jointkin/math/stats.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace jointkin {

namespace {

std::string num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

}  // namespace

std::vector<std::string> sensorWarnings(const ImuTrial& trial) {
  std::vector<std::string> w;
  const std::size_t n = trial.size();
  if (n < 5) return w;
  const Eigen::Matrix3Xd* blocks[4] = {&trial.acc1, &trial.gyr1, &trial.acc2, &trial.gyr2};
  const char* names[4] = {"acc1", "gyr1", "acc2", "gyr2"};
  for (int b = 0; b < 4; ++b) {
    const bool gyro = b % 2 == 1;
    for (int a = 0; a < 3; ++a) {
      const std::string ch = std::string(names[b]) + "_" + "xyz"[a];
      const auto row = blocks[b]->row(a);
      const double lo = row.minCoeff(), hi = row.maxCoeff();
      if (lo == hi) {
        w.push_back(ch + " is constant (" + num(lo) +
                    ") over the whole trial: a dead or disconnected sensor?");
        continue;
      }
      std::vector<double> x(n), d(n - 1);  // the row is strided: copied element-wise
      for (std::size_t k = 0; k < n; ++k) x[k] = row(static_cast<Eigen::Index>(k));
      for (std::size_t k = 1; k < n; ++k) d[k - 1] = std::abs(x[k] - x[k - 1]);
      const double med = median(x);
      // The sample-to-sample scale of the signal (robust), never 0.
      const double s = std::max(1.4826 * median(d), gyro ? 1e-4 : 1e-3);
      // Saturation: an extreme value held in runs of >= 3 samples, far from
      // the bulk of the signal (a quantised still signal repeats its extremes
      // too, but within a few steps of its median).
      for (const double ext : {hi, lo}) {
        if (std::abs(ext - med) < 10.0 * s) continue;
        std::size_t runs = 0, held = 0, first = n;
        for (std::size_t k = 0; k < n;) {
          std::size_t e = k;
          while (e < n && x[e] == ext) ++e;
          if (e - k >= 3) {
            ++runs;
            held += e - k;
            first = std::min(first, k);
          }
          k = e > k ? e : k + 1;
        }
        if (runs >= 2) {
          w.push_back(ch + " saturates at " + num(ext) + " (" + std::to_string(held) +
                      " samples in " + std::to_string(runs) + " runs, the first at t = " +
                      num(trial.t[first]) +
                      " s): angles there are unreliable; check the sensor's range setting");
        }
      }
      // Isolated spikes: one sample far from both neighbours, which agree.
      const double jump = std::max(30.0 * s, gyro ? 20.0 : 200.0);
      std::size_t spikes = 0, first = n;
      for (std::size_t k = 1; k + 1 < n; ++k) {
        if (std::abs(x[k] - x[k - 1]) > jump && std::abs(x[k] - x[k + 1]) > jump &&
            std::abs(x[k + 1] - x[k - 1]) < 0.25 * jump) {
          ++spikes;
          first = std::min(first, k);
        }
      }
      if (spikes > 0) {
        w.push_back(ch + ": " + std::to_string(spikes) +
                    " isolated spike(s) (one sample away from both neighbours by more than " +
                    num(jump) + (gyro ? " rad/s" : " m/s^2") + "), the first at t = " +
                    num(trial.t[first]) + " s; the robust losses down-weight them");
      }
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
  for (auto& w : sensorWarnings(trial)) c.warnings.push_back(std::move(w));
  if (read_info.resampled_gaps > 0) {
    c.warnings.push_back(
        "resampled onto a uniform grid: " + std::to_string(read_info.resampled_gaps) +
        " time steps were outside the tolerance");
  }
  return c;
}

}  // namespace jointkin
