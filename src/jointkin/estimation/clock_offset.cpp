#include "jointkin/estimation/clock_offset.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <thread>

#include "jointkin/error.hpp"
#include "jointkin/estimation/joint_center.hpp"
#include "jointkin/io/text_file.hpp"

namespace jointkin {

namespace {

/// The samples of `s` with times in [t0, t1].
SingleImu crop(const SingleImu& s, double t0, double t1) {
  const auto b = std::lower_bound(s.t.begin(), s.t.end(), t0) - s.t.begin();
  const auto e = std::upper_bound(s.t.begin(), s.t.end(), t1) - s.t.begin();
  SingleImu c;
  c.source = s.source;
  c.format = s.format;
  c.rate_hz = s.rate_hz;
  c.t.assign(s.t.begin() + b, s.t.begin() + e);
  c.lines.assign(s.lines.begin() + b, s.lines.begin() + e);
  c.acc = s.acc.middleCols(b, e - b);
  c.gyr = s.gyr.middleCols(b, e - b);
  return c;
}

}  // namespace

ClockOffsetCheck estimateClockOffset(const SingleImu& a, const SingleImu& b, double nominal,
                                     const ClockOffsetOptions& opt) {
  ClockOffsetCheck res;
  res.nominal_s = nominal;
  const double S = opt.search_s;
  // Window on sensor 1's clock where sensor 2 has data for every candidate.
  const double w0 = std::max(a.t.front(), b.t.front() + nominal + S);
  const double w1 = std::min({a.t.back(), b.t.back() + nominal - S, w0 + opt.window_s});
  if (!(w1 - w0 > 10.0)) {
    throw InputError(b.source, 0, 0,
                     "cannot estimate the clock offset: less than 10 s of overlap within +-" +
                         shortNumber(S) + " s of the nominal offset " + shortNumber(nominal) +
                         " s (give --clock-offset SECONDS)");
  }
  const SingleImu ca = crop(a, w0, w1);
  const SingleImu cb = crop(b, w0 - nominal - S - 0.5, w1 - nominal + S + 0.5);
  const double dt = 1.0 / std::min(a.rate_hz, b.rate_hz);
  PairOptions po;
  po.max_gap = 1000;
  po.offset_mode = OffsetMode::Given;
  JointCenterOptions jo;
  jo.max_samples = 800;
  jo.starts = 3;
  auto score = [&](double offset) {
    PairOptions po_local = po;
    po_local.clock_offset_s = offset;
    try {
      const PairResult p = pairImus(ca, cb, po_local);
      const ImuTrial& tr = p.trials.front();
      const PreparedTrial prep = prepareTrial(tr, std::nullopt);
      return estimateJointCenter(tr, prep, jo).rms_residual;
    } catch (const std::exception&) {
      return std::numeric_limits<double>::infinity();
    }
  };
  struct Point {
    double offset, residual;
  };
  // Scores the candidates in parallel (one joint-centre fit each).
  auto scoreAll = [&](std::vector<Point>& pts) {
    const unsigned n_threads = std::max(1u, std::min(4u, std::thread::hardware_concurrency()));
    std::vector<std::thread> pool;
    for (unsigned w = 0; w < n_threads; ++w) {
      pool.emplace_back([&, w] {
        for (std::size_t i = w; i < pts.size(); i += n_threads) {
          pts[i].residual = score(pts[i].offset);
        }
      });
    }
    for (auto& th : pool) th.join();
  };
  std::vector<Point> curve;
  const double h = std::max(dt, S / 40.0);
  for (double x = nominal - S; x <= nominal + S + 1e-9; x += h) curve.push_back({x, 0.0});
  scoreAll(curve);
  auto best = *std::min_element(curve.begin(), curve.end(), [](const Point& p, const Point& q) {
    return p.residual < q.residual;
  });
  if (!std::isfinite(best.residual)) {
    throw EstimationError(
        "cannot estimate the clock offset: the joint-centre fit failed "
        "for every candidate (too little motion?)");
  }
  // Whole samples around the best grid point, then a parabola.
  std::vector<Point> fine;
  for (double x = best.offset - h; x <= best.offset + h + 1e-9; x += dt) fine.push_back({x, 0.0});
  scoreAll(fine);
  const auto it = std::min_element(fine.begin(), fine.end(), [](const Point& p, const Point& q) {
    return p.residual < q.residual;
  });
  res.estimate_s = it->offset;
  res.residual = it->residual;
  if (it != fine.begin() && it + 1 != fine.end()) {
    const double ym = (it - 1)->residual, y0 = it->residual, yp = (it + 1)->residual;
    const double den = ym - 2.0 * y0 + yp;
    if (den > 0.0) res.estimate_s += 0.5 * dt * (ym - yp) / den;
  }
  double away = std::numeric_limits<double>::infinity();
  for (const Point& p : curve) {
    if (std::abs(p.offset - res.estimate_s) > 0.1) away = std::min(away, p.residual);
  }
  res.sharpness = away / std::max(res.residual, 1e-12);
  res.reliable = res.sharpness > 1.3;
  res.estimated = true;
  return res;
}

PairResult pairRecordings(const SingleImu& a, const SingleImu& b, const PairOptions& opt) {
  if (pairsByCounter(a, b, opt) || opt.offset_mode == OffsetMode::Given) {
    return pairImus(a, b, opt);
  }
  PairOptions po = opt;
  // Time stamps: is a shared clock plausible (the spans overlap by half the shorter)?
  const double overlap = std::min(a.t.back(), b.t.back()) - std::max(a.t.front(), b.t.front());
  const double shorter = std::min(a.t.back() - a.t.front(), b.t.back() - b.t.front());
  const bool shared = overlap >= 0.5 * shorter;
  const double nominal = shared ? 0.0 : a.t.front() - b.t.front();
  ClockOffsetOptions co;
  co.search_s = opt.max_offset_s;
  const bool apply = opt.offset_mode == OffsetMode::Estimate || !shared;
  ClockOffsetCheck check;
  try {
    check = estimateClockOffset(a, b, nominal, co);
  } catch (const std::exception& e) {
    if (apply) throw;
    // Only a check on files that share a clock: go on with offset 0.
    PairResult res = pairImus(a, b, po);
    res.warnings.push_back(std::string("clock offset not checked: ") + e.what());
    return res;
  }
  if (apply && !check.reliable) {
    throw EstimationError(
        "the clock offset estimate (" + shortNumber(check.estimate_s) +
        " s) is not distinct: the joint-centre residual varies by less than 30 % over the "
        "search range (too little motion, or motion that repeats within +-max-offset?); give "
        "--clock-offset SECONDS or a smaller --max-offset");
  }
  po.clock_offset_s = apply ? check.estimate_s : 0.0;
  PairResult res = pairImus(a, b, po);
  check.applied = apply;
  if (!apply) {
    const double dt = 1.0 / std::min(a.rate_hz, b.rate_hz);
    if (check.reliable && std::abs(check.estimate_s) > 2.0 * dt) {
      res.warnings.push_back(
          "the files look like one clock (they overlap in time), but the "
          "joint-centre residual is lowest at a clock offset of " +
          shortNumber(check.estimate_s) +
          " s; check the recording, or pair with --clock-offset estimate");
    }
  }
  res.offset_check = check;
  return res;
}

}  // namespace jointkin
