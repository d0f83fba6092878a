#include "jointkin/pairing/clock_offset.hpp"

#include <algorithm>
#include <exception>
#include <cmath>
#include <limits>

#include "jointkin/error.hpp"
#include "jointkin/estimation/joint_center.hpp"
#include "jointkin/io/text_file.hpp"
#include "jointkin/log.hpp"
#include "jointkin/parallel.hpp"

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
  const double lo = std::max(a.t.front(), b.t.front() + nominal + S);
  const double hi = std::min(a.t.back(), b.t.back() + nominal - S);
  double w0 = opt.at_end ? std::max(lo, hi - opt.window_s) : lo;
  double w1 = opt.at_end ? hi : std::min(hi, lo + opt.window_s);
  if (std::isfinite(opt.center_s)) {
    w0 = std::max(lo, std::min(opt.center_s - 0.5 * opt.window_s, hi - opt.window_s));
    w1 = std::min(hi, w0 + opt.window_s);
  }
  res.window_center_s = 0.5 * (w0 + w1);
  if (!(w1 - w0 > 10.0)) {
    throw InputError(b.source, 0, 0,
                     "cannot estimate the clock offset: less than 10 s of overlap within +-" +
                         shortNumber(S) + " s of the nominal offset " + shortNumber(nominal) +
                         " s; give the offset (clock_offset_s)",
                     Setting::ClockOffset);
  }
  SingleImu ca = crop(a, w0, w1);
  SingleImu cb = crop(b, w0 - nominal - S - 0.5, w1 - nominal + S + 0.5);
  // Gyro biases from the still start (paired at the nominal offset: a still
  // period outlasts the offset's uncertainty), as the estimators remove them.
  try {
    PairOptions pn;
    pn.max_gap = 1000;
    pn.clock_offset_s = nominal;
    const ImuTrial whole = pairImus(a, b, pn).trials.front();
    if (const auto still = initialStill(whole, 0.0)) {
      ca.gyr.colwise() -= still->s1.gyr_bias;
      cb.gyr.colwise() -= still->s2.gyr_bias;
    }
  } catch (const std::exception&) {
    // no still start to be found: biases stay
  }
  const double dt = 1.0 / std::min(a.rate_hz, b.rate_hz);
  PairOptions po;
  po.max_gap = 1000;
  po.offset_mode = OffsetMode::Given;
  // The criterion on a low-pass of rates and specific force, the joint centre
  // fitted to a subsample: the search's grid at 10 Hz and 800 samples (a
  // smooth residual curve over the offset); the refinement within a grid
  // step of its best on 3000 samples, low-passed where the motion's band
  // ends: the higher of the two sensors' automatic cut-offs for the angular
  // acceleration (chooseLowpass: 2.5 x the gyro's signal band), within
  // 10-20 Hz. Impacts carry the timing above 10 Hz where the gait has them;
  // where it has none, a higher cut-off adds only noise (measured on 120-s
  // simulated gaits, docs/formats.md: with impacts 0.02-0.36 ms off the true
  // offset at 10 Hz / 800 samples, at most 0.05 ms at 20 Hz / 3000; without,
  // consumer grade, 0.9 / 1.8 / 2.2 ms at 10 Hz / 800, 1.4 / 0.6 / 2.0 at
  // this rule's 10 Hz / 3000, 4.2 ms on the first at 20 Hz).
  struct Scoring {
    double lowpass_hz;
    std::size_t samples;
  };
  double band_hz = 0.0;
  for (const Eigen::Matrix3Xd* g : {&ca.gyr, &cb.gyr}) {
    const LowpassChoice c = chooseLowpass(*g, 1.0 / dt, std::nullopt, 0);
    band_hz = std::max(band_hz, c.cutoff_hz > 0.0 ? c.cutoff_hz : std::numeric_limits<double>::infinity());
  }
  const Scoring coarse{10.0, 800},
      refined{std::min({std::max(10.0, band_hz), 20.0, 0.4 / dt}), 3000};
  logger().debug("clock offset: refined at a {:.3g} Hz low-pass", refined.lowpass_hz);
  auto score = [&](double offset, const Scoring& sc) {
    PairOptions po_local = po;
    po_local.clock_offset_s = offset;
    try {
      const PairResult p = pairImus(ca, cb, po_local);
      ImuTrial tr = p.trials.front();
      for (Eigen::Matrix3Xd* m : {&tr.acc1, &tr.acc2, &tr.gyr1, &tr.gyr2}) {
        *m = lowpassZeroPhase(*m, sc.lowpass_hz, tr.rate_hz);
      }
      DerivativeOptions none;
      none.lowpass_hz = 0.0;
      const PreparedTrial prep = prepareTrial(tr, std::nullopt, none);
      JointCenterOptions jo;
      jo.max_samples = sc.samples;
      jo.starts = 3;
      jo.lowpass_hz = 0.0;  // low-passed above
      return estimateJointCenter(tr, prep, jo).rms_residual;
    } catch (const std::exception&) {
      return std::numeric_limits<double>::infinity();
    }
  };
  struct Point {
    double offset, residual;
  };
  // Scores the candidates in parallel (one joint-centre fit each).
  auto scoreAll = [&](std::vector<Point>& pts, const Scoring& sc) {
    parallelFor(pts.size(), 0, [&](std::size_t i) { pts[i].residual = score(pts[i].offset, sc); });
  };
  std::vector<Point> curve;
  const double h = std::max(dt, S / 40.0);
  for (double x = nominal - S; x <= nominal + S + 1e-9; x += h) curve.push_back({x, 0.0});
  scoreAll(curve, coarse);
  for (const Point& p : curve) {
    logger().trace("clock offset candidate {:.4f} s: joint-centre residual {:.4f} m/s^2", p.offset,
                  p.residual);
  }
  auto best = *std::min_element(curve.begin(), curve.end(), [](const Point& p, const Point& q) {
    return p.residual < q.residual;
  });
  if (!std::isfinite(best.residual)) {
    throw EstimationError(
        "cannot estimate the clock offset: the joint-centre fit failed "
        "for every candidate (too little motion?)");
  }
  auto lowest = [](const std::vector<Point>& pts) {
    return std::min_element(pts.begin(), pts.end(),
                            [](const Point& p, const Point& q) { return p.residual < q.residual; });
  };
  // Whole samples around the best grid point, then quarter samples around the
  // best of those, then a parabola through the lowest three (the curve is not
  // a parabola a sample away from its minimum).
  std::vector<Point> fine;
  for (double x = best.offset - h; x <= best.offset + h + 1e-9; x += dt) fine.push_back({x, 0.0});
  scoreAll(fine, refined);
  const double x1 = lowest(fine)->offset;
  std::vector<Point> finest;
  for (int k = -4; k <= 4; ++k) finest.push_back({x1 + 0.25 * dt * k, 0.0});
  scoreAll(finest, refined);
  for (const auto* pts : {&fine, &finest}) {
    for (const Point& p : *pts) {
      logger().trace("clock offset {:.5f} s: joint-centre residual {:.5f} m/s^2", p.offset,
                    p.residual);
    }
  }
  const auto it = lowest(finest);
  res.estimate_s = it->offset;
  if (it != finest.begin() && it + 1 != finest.end()) {
    const double ym = (it - 1)->residual, y0 = it->residual, yp = (it + 1)->residual;
    const double den = ym - 2.0 * y0 + yp;
    if (den > 0.0) res.estimate_s += 0.5 * 0.25 * dt * (ym - yp) / den;
  }
  // The residual at the estimate as the grid scored it: the sharpness
  // compares it with the grid's away from the estimate.
  res.residual = std::min(score(res.estimate_s, coarse), best.residual);
  double away = std::numeric_limits<double>::infinity();
  for (const Point& p : curve) {
    if (std::abs(p.offset - res.estimate_s) > 0.1) away = std::min(away, p.residual);
  }
  res.sharpness = away / std::max(res.residual, 1e-12);
  res.reliable = res.sharpness > 1.3;
  res.estimated = true;
  return res;
}

namespace {

/// The offset again at the end of the overlap (d.check: the start's); sets
/// d.drift (and moves d.offset_s to the start's estimate) when the two differ
/// by more than kClockDriftMinSamples. See kMaxClockDrift.
void estimateDrift(const SingleImu& a, const SingleImu& b, ClockOffsetOptions co, double dt,
                   ClockOffsetDecision& d) {
  const ClockOffsetCheck& start = d.check;
  if (!start.reliable) return;
  const double overlap = std::min(a.t.back(), b.t.back() + start.estimate_s) -
                         std::max(a.t.front(), b.t.front() + start.estimate_s);
  if (!(overlap >= kClockDriftMinOverlapS)) {
    // Said, not silent: 300 ppm on a 60-s gait gave 1.74 deg (0.056 on one clock).
    d.warnings.push_back("clock drift not checked: the overlap (" + shortNumber(overlap) +
                         " s) is shorter than the " + shortNumber(kClockDriftMinOverlapS) +
                         " s it needs; sensors whose clocks run apart (hundreds of ppm) give angles "
                         "that drift out of step: record on one clock or longer");
    return;
  }
  co.at_end = true;
  co.search_s = std::max(3.0 * dt, kMaxClockDrift * overlap);
  ClockOffsetCheck end;
  try {
    end = estimateClockOffset(a, b, start.estimate_s, co);
  } catch (const std::exception& e) {
    d.warnings.push_back(std::string("clock drift not checked: ") + e.what());
    return;
  }
  d.drift.end = end;
  if (!end.reliable) {
    d.warnings.push_back("clock drift not checked: the offset at the recording's end (" +
                         shortNumber(end.estimate_s) + " s) is not distinct");
    return;
  }
  const double change = end.estimate_s - start.estimate_s;
  const double span = end.window_center_s - start.window_center_s;
  if (!(span > 0.0) || std::abs(change) <= kClockDriftMinSamples * dt) return;
  // Sensor 2's times corrected by the first two's line, the offset is
  // estimated again in windows from the first to the last (each within 3
  // samples of the first's: with the drift left in, a window's estimate
  // would be the offset at its motion's middle, not its own, and a still
  // start moves that by seconds), and the least-squares line through them
  // refines the correction (one window's error is at most a few tenths of a
  // millisecond on gait, the rate's that over the span).
  const double rate0 = change / span;
  const double origin0 = start.window_center_s - start.estimate_s;  // sensor 2's clock
  const SingleImu bw = withClockRate(b, rate0, origin0);
  const int K = std::clamp(static_cast<int>(std::floor(overlap / co.window_s)), 3, kClockDriftWindows);
  std::vector<double> c, o;
  for (int i = 0; i < K; ++i) {
    ClockOffsetOptions ci = co;
    ci.at_end = false;
    ci.center_s = start.window_center_s + span * i / (K - 1);
    ci.search_s = 3.0 * dt;
    try {
      const ClockOffsetCheck m = estimateClockOffset(a, bw, start.estimate_s, ci);
      c.push_back(m.window_center_s);
      o.push_back(m.estimate_s);
    } catch (const std::exception&) {
      // a window without enough motion: left out of the fit
    }
  }
  if (c.size() < 2) {
    d.warnings.push_back("clock drift not corrected: too few windows with motion to fit its rate");
    return;
  }
  const double n = static_cast<double>(c.size());
  double mc = 0.0, mo = 0.0;
  for (std::size_t i = 0; i < c.size(); ++i) mc += c[i] / n, mo += o[i] / n;
  double scc = 0.0, sco = 0.0;
  for (std::size_t i = 0; i < c.size(); ++i) scc += (c[i] - mc) * (c[i] - mc), sco += (c[i] - mc) * (o[i] - mo);
  const double rate1 = sco / scc;
  double rss = 0.0;
  for (std::size_t i = 0; i < c.size(); ++i) rss += std::pow(o[i] - mo - rate1 * (c[i] - mc), 2);
  d.drift.fit_rms_s = std::sqrt(rss / n);
  d.drift.windows = static_cast<int>(c.size());
  // The two corrections composed (t2 -> t2w -> t1: the line's offset mo at
  // sensor 1's mc, i.e. at mc - mo on the corrected clock); as t1 = t2 +
  // offset + rate (t2 - origin) with the origin the sensor-2 time that lands
  // on mc.
  const ClockMap m = ClockMap::of(mo, rate1, mc - mo).after(ClockMap::of(0.0, rate0, origin0));
  d.drift.rate = m.scale - 1.0;
  d.drift.origin_s = (mc - m.shift) / m.scale;
  d.offset_s = mc - d.drift.origin_s;
  d.check.applied = true;
  d.drift.end.applied = true;
  d.warnings.push_back("sensor 2's clock runs " + shortNumber(d.drift.rate * 1e6) +
                       " ppm against sensor 1's (its offset " + shortNumber(start.estimate_s) +
                       " s at t = " + shortNumber(start.window_center_s) + " s, " +
                       shortNumber(end.estimate_s) + " s at t = " +
                       shortNumber(end.window_center_s) + " s; a line through " +
                       std::to_string(d.drift.windows) + " windows, " +
                       shortNumber(d.drift.fit_rms_s * 1e3) + " ms RMS off it): corrected");
}

}  // namespace

ClockOffsetDecision decideClockOffset(const SingleImu& a, const SingleImu& b,
                                      const PairOptions& opt) {
  ClockOffsetDecision d;
  d.offset_s = opt.clock_offset_s;
  // Time stamps. Files whose spans overlap by half the shorter are probably on
  // one clock (nominal offset 0); the offset that aligns their first samples
  // is searched too (recordings started together on separate clocks), and
  // is the only candidate for files that do not overlap.
  const double overlap = std::min(a.t.back(), b.t.back()) - std::max(a.t.front(), b.t.front());
  const double shorter = std::min(a.t.back() - a.t.front(), b.t.back() - b.t.front());
  const bool shared = overlap >= 0.5 * shorter;
  const double aligned = a.t.front() - b.t.front();
  const bool must = opt.offset_mode == OffsetMode::Estimate || !shared;  // no fallback
  ClockOffsetOptions co;
  co.search_s = opt.max_offset_s;
  std::vector<double> nominals;
  if (shared) nominals.push_back(0.0);
  if (!shared || std::abs(aligned) > co.search_s) nominals.push_back(aligned);
  ClockOffsetCheck& check = d.check;
  std::string failure;
  for (double nominal : nominals) {
    try {
      const ClockOffsetCheck c = estimateClockOffset(a, b, nominal, co);
      if (c.reliable && (!check.reliable || c.residual < check.residual)) check = c;
      if (!check.reliable && !check.estimated) check = c;
    } catch (const std::exception& e) {
      if (failure.empty()) failure = e.what();
    }
  }
  if (check.reliable) {
    failure.clear();
  } else if (check.estimated) {
    failure = "the clock offset estimate (" + shortNumber(check.estimate_s) +
              " s) is not distinct: the joint-centre residual varies by less than 30 % over the "
              "search range (too little motion, motion that repeats within the search range, or an "
              "offset beyond it?)";
  }
  if (!failure.empty()) {
    // (A failure that already gives the advice keeps it once.)
    const bool advised = failure.find("give the offset") != std::string::npos;
    if (must) {
      throw EstimationError(failure + (advised ? "" : "; give the offset (clock_offset_s)"),
                            Setting::ClockOffset);
    }
    // Files on one clock, and the check failed: go on with offset 0.
    d.warnings.push_back("clock offset not checked: " + failure +
                         "; paired with offset 0 (clock_offset_s: give the offset if the clocks differ)");
    return d;
  }
  // Apply the estimate unless the files share a clock and it agrees with 0
  // within its accuracy (measured: up to 0.62 samples; docs/formats.md), so
  // that a shared clock is not resampled by a fraction of a sample.
  const double dt = 1.0 / std::min(a.rate_hz, b.rate_hz);
  const bool apply = must || std::abs(check.estimate_s) > 1.5 * dt;
  d.offset_s = apply ? check.estimate_s : 0.0;
  check.applied = apply;
  if (apply && shared) {
    d.warnings.push_back(
        "the files overlap in time but their clocks differ: sensor 2's clock "
        "offset is estimated at " +
        shortNumber(check.estimate_s) + " s and applied");
  }
  if (opt.clock_drift) estimateDrift(a, b, co, dt, d);
  return d;
}

std::string clockDriftHint(const ImuTrial& trial) {
  const double duration = trial.size() > 1 ? trial.t.back() - trial.t.front() : 0.0;
  if (!(duration >= kClockDriftMinOverlapS)) return "";
  auto sensor = [&](int k) {
    SingleImu s;
    s.source = trial.source + (k == 1 ? " (sensor 1)" : " (sensor 2)");
    s.t = trial.t;
    s.lines.resize(trial.size());
    for (std::size_t i = 0; i < trial.size(); ++i) s.lines[i] = static_cast<long>(i) + 2;
    s.acc = k == 1 ? trial.acc1 : trial.acc2;
    s.gyr = k == 1 ? trial.gyr1 : trial.gyr2;
    s.rate_hz = trial.rate_hz;
    return s;
  };
  try {
    const SingleImu a = sensor(1), b = sensor(2);
    const double dt = 1.0 / trial.rate_hz;
    ClockOffsetOptions co;
    co.search_s = std::max(3.0 * dt, kMaxClockDrift * duration);
    const ClockOffsetCheck start = estimateClockOffset(a, b, 0.0, co);
    co.at_end = true;
    const ClockOffsetCheck end = estimateClockOffset(a, b, 0.0, co);
    const double change = end.estimate_s - start.estimate_s;
    if (start.reliable && end.reliable && std::abs(change) > 0.5 * dt) {
      return "the two sensors' samples drift apart in time: the joint centre puts sensor 2 " +
             shortNumber(start.estimate_s * 1e3) + " ms off sensor 1 at t = " +
             shortNumber(start.window_center_s) + " s and " + shortNumber(end.estimate_s * 1e3) +
             " ms at t = " + shortNumber(end.window_center_s) + " s (" +
             shortNumber(change / (end.window_center_s - start.window_center_s) * 1e6) +
             " ppm): they were not sampled on one clock. Pair the sensors' own recordings "
             "instead (the pairing finds and corrects a clock drift)";
    }
  } catch (const std::exception&) {
    // no hint to give
  }
  return "";
}

void rethrowWithClockDriftHint(const ImuTrial& trial) {
  const std::exception_ptr error = std::current_exception();
  std::string what;
  Setting setting = Setting::None;
  try {
    std::rethrow_exception(error);
  } catch (const EstimationError& e) {
    what = e.withoutAdvice();  // more iterations would not help
    setting = e.setting();
  }
  if (setting != Setting::MaxIterations) std::rethrow_exception(error);
  const std::string hint = clockDriftHint(trial);
  if (hint.empty()) std::rethrow_exception(error);
  throw EstimationError(what + "; " + hint);
}

PairResult pairRecordings(const SingleImu& a, const SingleImu& b, const PairOptions& opt) {
  if (pairsByCounter(a, b, opt) || opt.offset_mode == OffsetMode::Given) {
    return pairImus(a, b, opt);
  }
  const ClockOffsetDecision d = decideClockOffset(a, b, opt);
  PairOptions po = opt;
  po.clock_offset_s = d.offset_s;
  PairResult res = d.drift.rate != 0.0
                       ? pairImus(a, withClockRate(b, d.drift.rate, d.drift.origin_s), po)
                       : pairImus(a, b, po);
  for (const auto& w : d.warnings) res.warnings.push_back(w);
  // Nominal rates that differ by more than a clock drift is corrected (but
  // under 1 %, where they are taken as one rate): a drift the offset search
  // cannot follow (5000 ppm over 40 s: 20.8 deg RMS), or a real difference.
  const double ratio = a.rate_hz / b.rate_hz - 1.0;
  if (std::abs(ratio) > kMaxClockDrift && std::abs(ratio) < 0.01) {
    res.warnings.push_back("the files' sampling rates differ by " + shortNumber(std::abs(ratio) * 1e6) +
                           " ppm (" + shortNumber(a.rate_hz) + " and " + shortNumber(b.rate_hz) +
                           " Hz): if the sensors sample at one nominal rate, their clocks run that far "
                           "apart, beyond the " + shortNumber(kMaxClockDrift * 1e6) +
                           " ppm a drift is corrected by, and the angles drift out of step; check the "
                           "time stamps");
  }
  res.offset_check = d.check;
  res.drift = d.drift;
  return res;
}

}  // namespace jointkin
