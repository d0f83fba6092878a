#include "jointkin/pairing/pair.hpp"

#include <algorithm>
#include <cmath>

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

/// Times from the packet counter: counter / rate, the rate stated in the
/// metadata or else the one of the time stamps.
void timesFromCounter(SingleImu& s, double rate) {
  for (std::size_t k = 0; k < s.size(); ++k) s.t[k] = static_cast<double>(s.counter[k]) / rate;
  s.rate_hz = rate;
}

}  // namespace

bool pairsByCounter(const SingleImu& a, const SingleImu& b, const PairOptions& opt) {
  return opt.pair_by == PairBy::Counter || (opt.pair_by == PairBy::Auto && sharedCounter(a, b));
}

PairResult pairImus(const SingleImu& a_in, const SingleImu& b, const PairOptions& opt) {
  PairResult res;
  const SingleImu* pa = &a_in;
  SingleImu a_counted;
  SingleImu b2 = b;
  const bool by_counter = pairsByCounter(a_in, b, opt);
  if (by_counter) {
    for (const SingleImu* s : {&a_in, &b}) {
      if (s->counter.empty()) {
        throw InputError(s->source, 0, 0, "pairing by packet counter, but the file has none");
      }
    }
    const auto rate_of = [](const SingleImu& s) {
      return s.header_rate_hz > 0.0 ? s.header_rate_hz : s.rate_hz;
    };
    const double r1 = rate_of(a_in), r2 = rate_of(b);
    if (std::abs(r1 / r2 - 1.0) > 0.01) {
      throw InputError(b.source, 0, 0,
                       "pairing by packet counter needs one rate: " + shortNumber(r1) + " Hz and " +
                           shortNumber(r2) + " Hz (pair by time stamps instead)");
    }
    a_counted = a_in;
    timesFromCounter(a_counted, r1);
    timesFromCounter(b2, r1);
    pa = &a_counted;
    res.paired_by = "packet counter";
    if (opt.clock_offset_s != 0.0) {
      res.warnings.push_back("a clock offset does not apply when pairing by packet counter");
    }
  }
  const SingleImu& a = *pa;
  const double dt1 = 1.0 / a.rate_hz, dt2 = 1.0 / b2.rate_hz;
  const double rate = opt.rate_hz > 0 ? opt.rate_hz : std::min(a.rate_hz, b2.rate_hz);
  const double dt = 1.0 / rate;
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
  scan(a, dt1, res.interpolated1);
  // Clock offset of sensor 2 (given or estimated; 0 when both files share a clock).
  res.clock_offset_s = by_counter ? 0.0 : opt.clock_offset_s;
  for (double& x : b2.t) x += res.clock_offset_s;
  scan(b2, dt2, res.interpolated2);
  // Overlap, then pieces between long gaps.
  const double t0 = std::max(a.t.front(), b2.t.front()), t1 = std::min(a.t.back(), b2.t.back());
  if (!(t1 - t0 > 20 * dt)) {
    throw InputError(b.source, 0, 0,
                     "the two recordings do not overlap in time (after a clock "
                     "offset of " +
                         shortNumber(res.clock_offset_s) + " s)");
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
  for (const SingleImu* s : {&a, &b}) {
    for (const auto& w : s->warnings) res.warnings.push_back(w);
  }
  for (const auto& [u0, u1] : spans) {
    const auto n = static_cast<std::size_t>(std::floor((u1 - u0) / dt + 1e-6)) + 1;
    if (n < 20) continue;
    ImuTrial tr;
    tr.source = a.source + " + " + b.source;
    tr.resize(n);
    tr.rate_hz = rate;
    std::size_t j1 = 0, j2 = 0, k1 = 0, k2 = 0;
    for (std::size_t i = 0; i < n; ++i) {
      const double x = u0 + static_cast<double>(i) * dt;
      const auto c = static_cast<Eigen::Index>(i);
      tr.t[i] = x - t0;
      tr.acc1.col(c) = interp(a.t, a.acc, x, j1);
      tr.gyr1.col(c) = interp(a.t, a.gyr, x, k1);
      tr.acc2.col(c) = interp(b2.t, b2.acc, x, j2);
      tr.gyr2.col(c) = interp(b2.t, b2.gyr, x, k2);
    }
    res.trials.push_back(std::move(tr));
  }
  if (res.trials.empty()) throw InputError(a.source, 0, 0, "no piece of at least 20 samples");
  return res;
}

Json pairJson(const PairResult& pr, const std::string& imu1, const std::string& imu2) {
  Json v = Json::object();
  v["imu1"] = imu1;
  v["imu2"] = imu2;
  v["paired_by"] = pr.paired_by;
  v["clock_offset_s"] = pr.clock_offset_s;
  const ClockOffsetCheck& c = pr.offset_check;
  if (c.estimated) {
    Json& e = v["clock_offset_estimate"];
    e["estimate_s"] = c.estimate_s;
    e["nominal_s"] = c.nominal_s;
    e["applied"] = c.applied;
    e["residual_m_s2"] = c.residual;
    e["sharpness"] = c.sharpness;
    e["reliable"] = c.reliable;
  }
  v["interpolated_samples1"] = pr.interpolated1;
  v["interpolated_samples2"] = pr.interpolated2;
  v["rate_hz"] = pr.trials.front().rate_hz;
  v["warnings"] = pr.warnings;
  return v;
}

}  // namespace jointkin
