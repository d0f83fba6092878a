#include "jointkin/anatomy/gait_cycles.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

#include "jointkin/error.hpp"
#include "jointkin/io/angles_csv.hpp"
#include "jointkin/math/periodicity.hpp"
#include "jointkin/math/stats.hpp"
#include "jointkin/model/preprocess.hpp"

namespace jointkin {

namespace {

/// Zero-phase low-pass of one signal.
std::vector<double> lowpass(const std::vector<double>& x, double cutoff_hz, double rate_hz) {
  Eigen::Matrix3Xd m = Eigen::Matrix3Xd::Zero(3, static_cast<Eigen::Index>(x.size()));
  for (std::size_t k = 0; k < x.size(); ++k) m(0, static_cast<Eigen::Index>(k)) = x[k];
  const Eigen::Matrix3Xd f = lowpassZeroPhase(m, cutoff_hz, rate_hz);
  std::vector<double> y(x.size());
  for (std::size_t k = 0; k < x.size(); ++k) y[k] = f(0, static_cast<Eigen::Index>(k));
  return y;
}

void meanSd(const std::vector<double>& v, double* mean, double* sd) {
  double m = 0, s = 0;
  for (double x : v) m += x;
  m /= static_cast<double>(v.size());
  for (double x : v) s += (x - m) * (x - m);
  *mean = m;
  *sd = v.size() > 1 ? std::sqrt(s / static_cast<double>(v.size() - 1)) : 0.0;
}

}  // namespace

GaitEvents detectGaitEvents(const ImuTrial& trial, const GaitOptions& o) {
  const std::size_t n = trial.size();
  const double fs = trial.rate_hz;
  if (n < 10 || !(fs > 0)) throw EstimationError("gait events: too few samples");
  GaitEvents ev;
  // The shank's sagittal rate: the gyro's principal axis while it turns.
  Mat3 M = Mat3::Zero();
  for (Eigen::Index k = 0; k < trial.gyr2.cols(); ++k) {
    const Vec3 w = trial.gyr2.col(k);
    if (w.norm() > 0.5) M += w * w.transpose();
  }
  const Eigen::SelfAdjointEigenSolver<Mat3> es(M);
  Vec3 axis = es.eigenvectors().col(2).normalized();
  std::vector<double> rate(n);
  for (std::size_t k = 0; k < n; ++k) rate[k] = axis.dot(trial.gyr2.col(static_cast<Eigen::Index>(k)));
  if (std::abs(quantile(rate, 0.005)) > std::abs(quantile(rate, 0.995))) {
    axis = -axis;
    for (double& r : rate) r = -r;
  }
  ev.axis_S2 = axis;
  const std::vector<double> slow = lowpass(rate, 3.0, fs);

  // Stride period from the autocorrelation of the slow rate, at <= 50 Hz.
  const std::size_t dec = std::max<std::size_t>(1, static_cast<std::size_t>(fs / 50.0));
  std::vector<double> d;
  double mean = 0;
  for (std::size_t k = 0; k < n; k += dec) d.push_back(slow[k]);
  for (double v : d) mean += v;
  mean /= static_cast<double>(d.size());
  for (double& v : d) v -= mean;
  const double fd = fs / static_cast<double>(dec);
  const std::size_t lag = repetitionPeriod(d, static_cast<std::size_t>(o.min_stride_s * fd),
                                           static_cast<std::size_t>(o.max_stride_s * fd));
  if (lag == 0) {
    throw EstimationError("gait events: no stride period in " + std::to_string(o.min_stride_s) +
                          ".." + std::to_string(o.max_stride_s) + " s on the shank's gyro");
  }
  ev.stride_period_s = static_cast<double>(lag) / fd;
  const auto stride = static_cast<std::size_t>(ev.stride_period_s * fs);

  // Mid-swings: high peaks of the slow rate, 0.6 strides apart at least.
  // Walking swings the shank at 3-6 rad/s; under 1 rad/s it is no gait.
  const double p98 = quantile(slow, 0.98);
  if (p98 < 1.0) {
    throw EstimationError("gait events: the shank does not swing (98th percentile of its sagittal "
                          "rate " + std::to_string(static_cast<int>(p98 * kDegPerRad)) +
                          " deg/s; walking swings it at more than 57)");
  }
  const double level = 0.3 * p98;
  const auto gap = static_cast<std::size_t>(0.6 * static_cast<double>(stride));
  for (std::size_t k = 1; k + 1 < n; ++k) {
    if (!(slow[k] > level && slow[k] >= slow[k - 1] && slow[k] > slow[k + 1])) continue;
    if (!ev.mid_swings.empty() && k - ev.mid_swings.back() < gap) {
      if (slow[k] > slow[ev.mid_swings.back()]) ev.mid_swings.back() = k;
      continue;
    }
    ev.mid_swings.push_back(k);
  }
  if (ev.mid_swings.size() < 4) {
    throw EstimationError("gait events: only " + std::to_string(ev.mid_swings.size()) +
                          " mid-swings on the shank's gyro (at least 4 needed)");
  }

  // Heel strikes: the largest impact between two mid-swings.
  Eigen::Matrix3Xd acc = trial.acc2;
  const Eigen::Matrix3Xd acc_slow = lowpassZeroPhase(acc, 10.0, fs);
  std::vector<double> impact(n);
  for (std::size_t k = 0; k < n; ++k) {
    const auto i = static_cast<Eigen::Index>(k);
    impact[k] = (acc.col(i) - acc_slow.col(i)).norm();
  }
  const double floor = std::max(quantile(impact, 0.5), 1e-9);
  std::size_t clear = 0, strides = 0;
  std::vector<std::size_t> strikes;
  for (std::size_t i = 0; i < ev.mid_swings.size(); ++i) {
    // The strike follows its mid-swing within a stride (and before the next one).
    const std::size_t a = ev.mid_swings[i];
    // (The filters' edges: no strike within 0.2 s of the trial's end.)
    const std::size_t guard = static_cast<std::size_t>(0.2 * fs) + 1;
    const std::size_t b = std::min(i + 1 < ev.mid_swings.size() ? ev.mid_swings[i + 1] : n,
                                   std::min(n, a + stride));
    std::size_t best = a;
    for (std::size_t k = a; k < b; ++k) {
      if (impact[k] > impact[best]) best = k;
    }
    if (best + guard >= n) continue;  // too near the end to tell
    ++strides;
    // The largest transient must be a peak inside the window, not at its edge.
    if (best > a && best + 1 < b && impact[best] >= 4.0 * floor) {
      ++clear;
      strikes.push_back(best);
    }
  }
  // A heel strike is an impact like the trial's typical one: the strides
  // that fade into a pause (the leg still swinging, the foot set down
  // softly) have none.
  if (!strikes.empty()) {
    std::vector<double> sizes;
    for (std::size_t k : strikes) sizes.push_back(impact[k]);
    const double typical = quantile(sizes, 0.5);
    std::vector<std::size_t> kept;
    for (std::size_t k : strikes) {
      if (impact[k] >= 0.2 * typical) kept.push_back(k);
    }
    strides -= strikes.size() - kept.size();
    clear = kept.size();
    strikes = std::move(kept);
  }
  ev.impact_fraction = strides > 0 ? static_cast<double>(clear) / static_cast<double>(strides) : 0;
  if (ev.impact_fraction >= 0.8) {
    ev.heel_strikes = std::move(strikes);
    ev.boundary = "heel strike";
  } else {
    ev.boundary = "mid-swing";
  }
  return ev;
}

GaitCycles gaitCycles(const ImuTrial& trial, const std::vector<Vec3>& angles_deg,
                      const GaitOptions& o) {
  if (angles_deg.size() != trial.size()) {
    throw EstimationError("gait cycles: " + std::to_string(angles_deg.size()) + " angle rows for " +
                          std::to_string(trial.size()) + " trial samples");
  }
  GaitCycles c;
  c.events = detectGaitEvents(trial, o);
  const auto& bounds =
      c.events.boundary == "heel strike" ? c.events.heel_strikes : c.events.mid_swings;
  const bool from_strike = c.events.boundary == "heel strike";
  std::vector<double> gaps;
  for (std::size_t i = 0; i + 1 < bounds.size(); ++i) {
    gaps.push_back(static_cast<double>(bounds[i + 1] - bounds[i]));
  }
  const double median = quantile(gaps, 0.5);
  for (std::size_t i = 0; i + 1 < bounds.size(); ++i) {
    const double g = gaps[i];
    if (g >= 0.6 * median && g <= 1.5 * median) {
      c.begin.push_back(bounds[i]);
      c.end.push_back(bounds[i + 1]);
    }
  }
  const std::size_t nc = c.begin.size();
  if (nc < 3) {
    throw EstimationError("gait cycles: only " + std::to_string(nc) + " cycles found (at least 3 needed)");
  }
  const int m = std::max(3, o.points);
  std::vector<double> strides, rom[3], fmax, fmin, stance;
  std::vector<std::vector<Vec3>> cyc(nc, std::vector<Vec3>(static_cast<std::size_t>(m)));
  for (std::size_t i = 0; i < nc; ++i) {
    const double a = static_cast<double>(c.begin[i]), b = static_cast<double>(c.end[i]);
    strides.push_back(trial.t[c.end[i]] - trial.t[c.begin[i]]);
    Vec3 lo = Vec3::Constant(1e300), hi = Vec3::Constant(-1e300);
    for (std::size_t k = c.begin[i]; k <= c.end[i]; ++k) {
      lo = lo.cwiseMin(angles_deg[k]);
      hi = hi.cwiseMax(angles_deg[k]);
    }
    for (int j = 0; j < 3; ++j) rom[j].push_back(hi[j] - lo[j]);
    fmax.push_back(hi[0]);
    fmin.push_back(lo[0]);
    double sp = -1e300;
    for (int p = 0; p < m; ++p) {
      const double x = a + (b - a) * p / (m - 1);
      const auto j = std::min(static_cast<std::size_t>(x), trial.size() - 2);
      const double w = x - static_cast<double>(j);
      const Vec3 v = (1 - w) * angles_deg[j] + w * angles_deg[j + 1];
      cyc[i][static_cast<std::size_t>(p)] = v;
      if (p <= (m - 1) * 2 / 5) sp = std::max(sp, v[0]);
    }
    stance.push_back(sp);
  }
  meanSd(strides, &c.stride_mean_s, &c.stride_sd_s);
  c.cadence_steps_min = 120.0 / c.stride_mean_s;
  for (int j = 0; j < 3; ++j) meanSd(rom[j], &c.rom_mean_deg[j], &c.rom_sd_deg[j]);
  meanSd(fmax, &c.flexion_max_mean_deg, &c.flexion_max_sd_deg);
  meanSd(fmin, &c.flexion_min_mean_deg, &c.flexion_min_sd_deg);
  if (from_strike) {
    meanSd(stance, &c.stance_peak_mean_deg, &c.stance_peak_sd_deg);
  } else {
    c.stance_peak_mean_deg = c.stance_peak_sd_deg = std::numeric_limits<double>::quiet_NaN();
  }
  c.mean_deg.assign(static_cast<std::size_t>(m), Vec3::Zero());
  c.sd_deg.assign(static_cast<std::size_t>(m), Vec3::Zero());
  for (std::size_t p = 0; p < static_cast<std::size_t>(m); ++p) {
    Vec3 mu = Vec3::Zero(), v = Vec3::Zero();
    for (const auto& cy : cyc) mu += cy[p];
    mu /= static_cast<double>(nc);
    for (const auto& cy : cyc) v += (cy[p] - mu).cwiseAbs2();
    c.mean_deg[p] = mu;
    c.sd_deg[p] = (v / static_cast<double>(nc - 1)).cwiseSqrt();
  }
  return c;
}

Json gaitCyclesJson(const GaitCycles& c, const std::vector<double>& t) {
  Json v = Json::object();
  v["boundary"] = c.events.boundary;
  v["cycles"] = c.begin.size();
  v["stride_period_s"] = c.events.stride_period_s;
  v["stride_time_s"] = {{"mean", c.stride_mean_s}, {"sd", c.stride_sd_s}};
  v["cadence_steps_per_min"] = c.cadence_steps_min;
  v["impact_fraction"] = c.events.impact_fraction;
  v["shank_axis_S2"] = c.events.axis_S2;
  auto ms = [](double m, double s) { return Json{{"mean", m}, {"sd", s}}; };
  Json& r = v["range_of_motion_deg"];
  for (int k = 0; k < 3; ++k) r[kAnatomicalAxes[k]] = ms(c.rom_mean_deg[k], c.rom_sd_deg[k]);
  v["flexion_max_deg"] = ms(c.flexion_max_mean_deg, c.flexion_max_sd_deg);
  v["flexion_min_deg"] = ms(c.flexion_min_mean_deg, c.flexion_min_sd_deg);
  v["stance_peak_flexion_deg"] = ms(c.stance_peak_mean_deg, c.stance_peak_sd_deg);
  Json& b = v["cycle_start_s"] = Json::array();
  for (std::size_t i = 0; i < c.begin.size(); ++i) b.push_back(t[c.begin[i]]);
  Json& e = v["cycle_end_s"] = Json::array();
  for (std::size_t i = 0; i < c.end.size(); ++i) e.push_back(t[c.end[i]]);
  Json& hs = v["heel_strikes_s"] = Json::array();
  for (std::size_t k : c.events.heel_strikes) hs.push_back(t[k]);
  Json& mc = v["mean_cycle_deg"] = Json::array();
  Json& sc = v["sd_cycle_deg"] = Json::array();
  for (std::size_t p = 0; p < c.mean_deg.size(); ++p) {
    mc.push_back({c.mean_deg[p][0], c.mean_deg[p][1], c.mean_deg[p][2]});
    sc.push_back({c.sd_deg[p][0], c.sd_deg[p][1], c.sd_deg[p][2]});
  }
  v["columns"] = {kAnatomicalAxes[0], kAnatomicalAxes[1], kAnatomicalAxes[2]};
  return v;
}

Json gaitReport(const ImuTrial& trial, const std::vector<Vec3>& angles_deg, std::string* warning) {
  warning->clear();
  try {
    return gaitCyclesJson(gaitCycles(trial, angles_deg), trial.t);
  } catch (const EstimationError& e) {
    *warning = std::string("gait cycles: ") + e.what();
    Json v = Json::object();
    v["error"] = e.what();
    return v;
  }
}

}  // namespace jointkin
