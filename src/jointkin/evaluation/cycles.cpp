#include "jointkin/evaluation/cycles.hpp"

#include <algorithm>
#include <cmath>

#include "jointkin/error.hpp"
#include "jointkin/evaluation/evaluate.hpp"
#include "jointkin/math/periodicity.hpp"

namespace jointkin {

CycleStats analyseCycles(const AnglesTable& angles, const CycleOptions& opt) {
  const std::size_t n_all = angles.t.size();
  if (n_all < 10) throw EstimationError("too few samples for cycle analysis");
  const double dt = (angles.t.back() - angles.t.front()) / static_cast<double>(n_all - 1);
  std::size_t k0 = 0;
  while (k0 < n_all && angles.t[k0] < angles.t.front() + opt.skip_s) ++k0;
  const std::size_t n = n_all - k0;
  if (opt.anatomical && angles.anatomical_deg.size() != n_all) {
    throw EstimationError("the angles have no anatomical columns (flexion_deg, adduction_deg, rotation_deg)");
  }
  // The angles, unwrapped along time so that a crossing of +-180 is no jump.
  std::vector<Vec3> e(n);
  for (std::size_t k = 0; k < n; ++k) {
    e[k] = opt.anatomical ? angles.anatomical_deg[k0 + k] : eulerDegrees(angles.q_S1S2[k0 + k], angles.euler);
    if (k > 0) {
      for (int a = 0; a < 3; ++a) {
        while (e[k][a] - e[k - 1][a] > 180.0) e[k][a] -= 360.0;
        while (e[k][a] - e[k - 1][a] < -180.0) e[k][a] += 360.0;
      }
    }
  }
  CycleStats c;
  Vec3 mean = Vec3::Zero(), var = Vec3::Zero();
  for (const auto& v : e) mean += v;
  mean /= static_cast<double>(n);
  for (const auto& v : e) var += (v - mean).cwiseAbs2();
  c.axis = opt.axis;
  if (c.axis < 0) var.maxCoeff(&c.axis);
  const int ax = c.axis;
  // Period from the autocorrelation within the search range.
  std::vector<double> s(n);
  for (std::size_t k = 0; k < n; ++k) s[k] = e[k][ax] - mean[ax];
  const auto lag0 = static_cast<std::size_t>(opt.min_period_s / dt);
  const auto lag1 = static_cast<std::size_t>(opt.max_period_s / dt);
  const std::size_t best = repetitionPeriod(s, lag0, lag1);
  if (best == 0)
    throw EstimationError("no repetition found: the movement has no cycle period in " +
                          std::to_string(opt.min_period_s) + ".." +
                          std::to_string(opt.max_period_s) + " s");
  c.period_s = static_cast<double>(best) * dt;
  // Peaks: the maximum of each stretch above the mean, at least 0.7 periods apart.
  const auto min_gap = static_cast<std::size_t>(0.7 * static_cast<double>(best));
  for (std::size_t k = 1; k + 1 < n; ++k) {
    if (!(s[k] > 0 && s[k] >= s[k - 1] && s[k] > s[k + 1])) continue;
    const std::size_t lo = k > min_gap ? k - min_gap : 0, hi = std::min(n - 1, k + min_gap);
    bool is_max = true;
    for (std::size_t j = lo; j <= hi && is_max; ++j) is_max = s[j] <= s[k] || j == k;
    if (is_max && (c.peaks.empty() || k - c.peaks.back() >= min_gap)) c.peaks.push_back(k);
  }
  if (c.peaks.size() < 4) {
    throw EstimationError("only " + std::to_string(c.peaks.size() > 0 ? c.peaks.size() - 1 : 0) +
                          " cycles found (at least 3 needed)");
  }
  c.cycles = c.peaks.size() - 1;
  // Resample each cycle to `points` normalised samples (linear).
  const int m = std::max(3, opt.points);
  std::vector<std::vector<Vec3>> cyc(c.cycles, std::vector<Vec3>(static_cast<std::size_t>(m)));
  for (std::size_t i = 0; i < c.cycles; ++i) {
    const double a = static_cast<double>(c.peaks[i]), b = static_cast<double>(c.peaks[i + 1]);
    for (int p = 0; p < m; ++p) {
      const double x = a + (b - a) * p / (m - 1);
      const auto j = std::min(static_cast<std::size_t>(x), n - 2);
      const double w = x - static_cast<double>(j);
      cyc[i][static_cast<std::size_t>(p)] = (1 - w) * e[j] + w * e[j + 1];
    }
  }
  c.mean_cycle_deg.assign(static_cast<std::size_t>(m), Vec3::Zero());
  c.sigma_cycle_deg.assign(static_cast<std::size_t>(m), Vec3::Zero());
  for (int p = 0; p < m; ++p) {
    const auto pi = static_cast<std::size_t>(p);
    Vec3 mu = Vec3::Zero(), v = Vec3::Zero();
    for (const auto& cy : cyc) mu += cy[pi];
    mu /= static_cast<double>(c.cycles);
    for (const auto& cy : cyc) v += (cy[pi] - mu).cwiseAbs2();
    c.mean_cycle_deg[pi] = mu;
    c.sigma_cycle_deg[pi] = (v / static_cast<double>(c.cycles - 1)).cwiseSqrt();
    c.mean_sigma_deg += c.sigma_cycle_deg[pi];
    c.max_sigma_deg = c.max_sigma_deg.cwiseMax(c.sigma_cycle_deg[pi]);
  }
  c.mean_sigma_deg /= static_cast<double>(m);
  for (auto& p : c.peaks) p += k0;
  return c;
}

Json cyclesJson(const CycleStats& c, const EulerSequence& euler, bool anatomical) {
  auto axes = [&](const Vec3& x) { return anatomical ? anatomicalAxesJson(x) : axesJson(x, euler); };
  Json v = Json::object();
  v["peak_axis"] = anatomical ? std::string(kAnatomicalAxes[c.axis])
                              : std::string(1, static_cast<char>('x' + euler.axes[c.axis]));
  v["period_s"] = c.period_s;
  v["cycles"] = c.cycles;
  v["mean_sigma_deg"] = axes(c.mean_sigma_deg);
  v["max_sigma_deg"] = axes(c.max_sigma_deg);
  Json& mc = v["mean_cycle_deg"] = Json::array();
  Json& sc = v["sigma_cycle_deg"] = Json::array();
  for (std::size_t p = 0; p < c.mean_cycle_deg.size(); ++p) {
    mc.push_back(c.mean_cycle_deg[p]);
    sc.push_back(c.sigma_cycle_deg[p]);
  }
  return v;
}

}  // namespace jointkin
