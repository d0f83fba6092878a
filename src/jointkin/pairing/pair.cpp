#include "jointkin/pairing/pair.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "jointkin/error.hpp"
#include "jointkin/io/text_file.hpp"

namespace jointkin {

namespace {

/// Linear interpolation of one channel set at time x (sorted t, hint j).
Vec3 interp(const std::vector<double>& t, const Eigen::Matrix3Xd& m, double x, std::size_t& j) {
  while (j + 2 < t.size() && t[j + 1] <= x) ++j;
  const double w = std::clamp((x - t[j]) / (t[j + 1] - t[j]), 0.0, 1.0);
  const auto a = static_cast<Eigen::Index>(j);
  return (1 - w) * m.col(a) + w * m.col(a + 1);
}

}  // namespace

namespace {

/// Whether the two files' packet counters count one shared clock: both MT
/// Manager exports (one recording of an Xsens system numbers the packets of
/// all its sensors alike) with overlapping counter ranges.
bool sharedCounter(const SingleImu& a, const SingleImu& b) {
  if (a.counter.empty() || b.counter.empty()) return false;
  if (a.format != ImuFormat::XsensMtManager || b.format != ImuFormat::XsensMtManager) return false;
  return std::max(a.counter.front(), b.counter.front()) <
         std::min(a.counter.back(), b.counter.back());
}

}  // namespace

void timesFromCounters(const std::vector<SingleImu*>& imus) {
  for (const SingleImu* s : imus) {
    if (s->counter.empty()) {
      throw InputError(s->source, 0, 0, "pairing by packet counter, but the file has none");
    }
  }
  const auto rate_of = [](const SingleImu& s) {
    return s.header_rate_hz > 0.0 ? s.header_rate_hz : s.rate_hz;
  };
  const double r1 = rate_of(*imus[0]);
  for (std::size_t i = 1; i < imus.size(); ++i) {
    const double r2 = rate_of(*imus[i]);
    if (std::abs(r1 / r2 - 1.0) > 0.01) {
      throw InputError(imus[i]->source, 0, 0,
                       "pairing by packet counter needs one rate: " + shortNumber(r1) + " Hz and " +
                           shortNumber(r2) + " Hz (pair by time stamps instead)");
    }
  }
  // Times from the packet counter: counter / rate, the rate stated in the
  // metadata or else the one of the time stamps.
  for (SingleImu* s : imus) {
    for (std::size_t k = 0; k < s->size(); ++k) s->t[k] = static_cast<double>(s->counter[k]) / r1;
    s->rate_hz = r1;
  }
}

bool pairsByCounter(const SingleImu& a, const SingleImu& b, const PairOptions& opt) {
  return opt.pair_by == PairBy::Counter || (opt.pair_by == PairBy::Auto && sharedCounter(a, b));
}

std::vector<ChainTrial> resampleOnOneClock(const std::vector<const SingleImu*>& imus,
                                           const std::vector<double>& offsets,
                                           const std::vector<std::string>& names,
                                           const PairOptions& opt,
                                           std::vector<std::size_t>& interpolated) {
  const std::size_t S = imus.size();
  double rate = opt.rate_hz;
  if (!(rate > 0.0)) {
    // The lowest rate; the first recording's when all are within 1 % of it
    // (one nominal rate on clocks that run a few ppm apart): its samples are
    // then kept as they are (the grid starts on one of them, below).
    rate = imus[0]->rate_hz;
    bool one_nominal = true;
    for (const SingleImu* s : imus) {
      rate = std::min(rate, s->rate_hz);
      one_nominal = one_nominal && std::abs(s->rate_hz / imus[0]->rate_hz - 1.0) < 0.01;
    }
    if (one_nominal) rate = imus[0]->rate_hz;
  }
  const double dt = 1.0 / rate;
  interpolated.assign(S, 0);
  // The recordings on the common clock: their times plus their offsets (a
  // copy only of those whose clock moves).
  std::vector<SingleImu> moved;
  moved.reserve(S);
  std::vector<const SingleImu*> on_clock(S);
  // Dropouts: steps of more than 1.5 nominal steps.
  struct Gap {
    double t0, t1;
  };
  std::vector<Gap> long_gaps;
  auto scan = [&](const SingleImu& s, double step, std::size_t& filled) {
    for (std::size_t k = 1; k < s.size(); ++k) {
      const double d = s.t[k] - s.t[k - 1];
      if (d <= 1.5 * step) continue;
      const long missing = std::lround(d / step) - 1;
      if (missing <= opt.max_gap) {
        filled += static_cast<std::size_t>(missing);
        continue;
      }
      if (!opt.split_at_gaps) {
        throw InputError(s.source, s.lines[k], 1,
                         "dropout of " + std::to_string(missing) + " samples (" + shortNumber(d) +
                             " s) after t = " + shortNumber(s.t[k - 1]) + " s; at most " + std::to_string(opt.max_gap) +
                             " are interpolated (max_gap); split the recording at long gaps "
                             "to keep the pieces as separate trials (split_at_gaps)",
                         Setting::SplitAtGaps);
      }
      long_gaps.push_back({s.t[k - 1], s.t[k]});
    }
  };
  double t0 = -std::numeric_limits<double>::infinity(), t1 = std::numeric_limits<double>::infinity();
  std::size_t first_end = 0;
  for (std::size_t i = 0; i < S; ++i) {
    on_clock[i] = imus[i];
    if (offsets[i] != 0.0) {
      moved.push_back(*imus[i]);
      for (double& x : moved.back().t) x += offsets[i];
      on_clock[i] = &moved.back();
    }
    const SingleImu& s = *on_clock[i];
    scan(s, 1.0 / s.rate_hz, interpolated[i]);
    t0 = std::max(t0, s.t.front());
    if (s.t.back() < t1) {
      t1 = s.t.back();
      first_end = i;
    }
  }
  // Overlap, then pieces between long gaps.
  if (!(t1 - t0 > 20 * dt)) {
    if (S == 2) {
      throw InputError(imus[1]->source, 0, 0,
                       "the two recordings do not overlap in time (after a clock "
                       "offset of " +
                           shortNumber(offsets[1]) + " s)");
    }
    throw InputError(imus[first_end]->source, 0, 0,
                     "the recordings do not overlap in time: this one ends before another "
                     "begins (after the clock offsets)");
  }
  std::sort(long_gaps.begin(), long_gaps.end(),
            [](const Gap& x, const Gap& y) { return x.t0 < y.t0; });
  std::vector<std::pair<double, double>> spans;
  double s0 = t0;
  for (const auto& g : long_gaps) {
    if (g.t1 <= s0 || g.t0 >= t1) continue;
    if (g.t0 > s0) spans.emplace_back(s0, g.t0);
    s0 = std::max(s0, g.t1);
  }
  if (t1 > s0) spans.emplace_back(s0, t1);
  std::string source;
  for (const SingleImu* s : imus) source += (source.empty() ? "" : " + ") + s->source;
  std::vector<ChainTrial> pieces;
  // Each piece's grid starts on the first recording's first sample in it, so
  // that at its rate those samples are not interpolated; times on the first
  // recording's clock from its first sample (a reference on that clock lines
  // up; 0 when it starts last).
  const std::vector<double>& t_first = on_clock[0]->t;
  const double origin = t_first.front();
  for (auto [u0, u1] : spans) {
    const auto at = std::lower_bound(t_first.begin(), t_first.end(), u0 - 1e-9 * dt);
    if (at != t_first.end() && *at < u1 && *at - u0 < dt) u0 = std::max(u0, *at);
    const auto n = static_cast<std::size_t>(std::floor((u1 - u0) / dt + 1e-6)) + 1;
    if (n < 20) continue;
    ChainTrial tr;
    tr.source = source;
    tr.names = names;
    tr.rate_hz = rate;
    tr.t.resize(n);
    tr.acc.assign(S, Eigen::Matrix3Xd(3, static_cast<Eigen::Index>(n)));
    tr.gyr.assign(S, Eigen::Matrix3Xd(3, static_cast<Eigen::Index>(n)));
    for (std::size_t i = 0; i < n; ++i) tr.t[i] = u0 + static_cast<double>(i) * dt - origin;
    for (std::size_t k = 0; k < S; ++k) {
      const SingleImu& s = *on_clock[k];
      std::size_t j = 0, l = 0;
      for (std::size_t i = 0; i < n; ++i) {
        const double x = u0 + static_cast<double>(i) * dt;
        const auto c = static_cast<Eigen::Index>(i);
        tr.acc[k].col(c) = interp(s.t, s.acc, x, j);
        tr.gyr[k].col(c) = interp(s.t, s.gyr, x, l);
      }
    }
    pieces.push_back(std::move(tr));
  }
  if (pieces.empty()) throw InputError(imus[0]->source, 0, 0, "no piece of at least 20 samples");
  return pieces;
}

PairResult pairImus(const SingleImu& a_in, const SingleImu& b, const PairOptions& opt) {
  PairResult res;
  const SingleImu* pa = &a_in;
  const SingleImu* pb = &b;
  SingleImu a_counted, b_counted;
  const bool by_counter = pairsByCounter(a_in, b, opt);
  if (by_counter) {
    a_counted = a_in;
    b_counted = b;
    timesFromCounters({&a_counted, &b_counted});
    pa = &a_counted;
    pb = &b_counted;
    res.paired_by = "packet counter";
    if (opt.clock_offset_s != 0.0) {
      res.warnings.push_back("a clock offset does not apply when pairing by packet counter");
    }
  }
  // Clock offset of sensor 2 (given or estimated; 0 when both files share a clock).
  res.clock_offset_s = by_counter ? 0.0 : opt.clock_offset_s;
  std::vector<std::size_t> filled;
  std::vector<ChainTrial> pieces =
      resampleOnOneClock({pa, pb}, {0.0, res.clock_offset_s}, {"1", "2"}, opt, filled);
  res.interpolated1 = filled[0];
  res.interpolated2 = filled[1];
  for (const SingleImu* s : {&a_in, &b}) {
    for (const auto& w : s->warnings) res.warnings.push_back(w);
  }
  for (ChainTrial& c : pieces) {
    ImuTrial tr;
    tr.source = c.source;
    tr.t = std::move(c.t);
    tr.rate_hz = c.rate_hz;
    tr.acc1 = std::move(c.acc[0]);
    tr.gyr1 = std::move(c.gyr[0]);
    tr.acc2 = std::move(c.acc[1]);
    tr.gyr2 = std::move(c.gyr[1]);
    res.trials.push_back(std::move(tr));
  }
  return res;
}

Json clockOffsetJson(const ClockOffsetCheck& c) {
  Json e = Json::object();
  e["estimate_s"] = c.estimate_s;
  e["nominal_s"] = c.nominal_s;
  e["applied"] = c.applied;
  e["residual_m_s2"] = c.residual;
  e["sharpness"] = c.sharpness;
  e["reliable"] = c.reliable;
  e["window_center_s"] = c.window_center_s;
  return e;
}

void addClockDriftJson(Json& v, const ClockDrift& d) {
  if (!d.end.estimated) return;
  v["clock_rate_ppm"] = d.rate * 1e6;
  v["clock_rate_origin_s"] = d.origin_s;
  v["clock_rate_windows"] = d.windows;
  v["clock_rate_fit_rms_s"] = d.fit_rms_s;
  v["clock_offset_end_estimate"] = clockOffsetJson(d.end);
}

SingleImu withClockRate(const SingleImu& s, double rate, double origin_s) {
  SingleImu c = s;
  for (double& x : c.t) x += rate * (x - origin_s);
  return c;
}

Json pairJson(const PairResult& pr, const std::string& imu1, const std::string& imu2) {
  Json v = Json::object();
  v["imu1"] = imu1;
  v["imu2"] = imu2;
  v["paired_by"] = pr.paired_by;
  v["clock_offset_s"] = pr.clock_offset_s;
  if (pr.offset_check.estimated) v["clock_offset_estimate"] = clockOffsetJson(pr.offset_check);
  addClockDriftJson(v, pr.drift);
  v["interpolated_samples1"] = pr.interpolated1;
  v["interpolated_samples2"] = pr.interpolated2;
  v["rate_hz"] = pr.trials.front().rate_hz;
  v["warnings"] = pr.warnings;
  return v;
}

}  // namespace jointkin
