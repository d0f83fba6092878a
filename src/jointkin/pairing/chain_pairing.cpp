#include "jointkin/pairing/chain_pairing.hpp"

#include "jointkin/error.hpp"
#include "jointkin/pairing/clock_offset.hpp"

namespace jointkin {

void checkChainPairOptions(const PairOptions& options) {
  if (options.offset_mode == OffsetMode::Given && options.clock_offset_s != 0.0) {
    throw InputError::badSetting(Setting::ClockOffset,
                                 "a chain's clock offsets are found per joint; a given offset is "
                                 "for two files (give 0 for recordings on one clock, or estimate)");
  }
}

ChainPairResult pairChainRecordings(const std::vector<SingleImu>& imus,
                                    const std::vector<std::string>& names, const ChainSpec& spec,
                                    const PairOptions& options) {
  const std::size_t S = imus.size();
  if (names.size() != S || spec.joints.size() + 1 != S) {
    throw std::invalid_argument("pairChainRecordings: one name per recording, a tree over them");
  }
  checkChainPairOptions(options);
  ChainPairResult res;
  res.clock_offsets_s.assign(S, 0.0);
  res.offset_checks.assign(S, ClockOffsetCheck{});
  std::vector<SingleImu> counted;
  std::vector<const SingleImu*> use;
  for (const auto& s : imus) use.push_back(&s);
  bool by_counter = true;
  for (const auto& l : spec.joints)
    by_counter = by_counter && pairsByCounter(imus[l.parent], imus[l.child], options);
  if (by_counter) {
    counted = imus;
    std::vector<SingleImu*> all;
    for (auto& s : counted) all.push_back(&s);
    timesFromCounters(all);
    for (std::size_t i = 0; i < S; ++i) use[i] = &counted[i];
    res.paired_by = "packet counter";
  }
  // Each sensor's clock on the root's.
  std::vector<ClockMap> to_root(S);
  res.drifts.assign(S, ClockDrift{});
  if (!by_counter && options.offset_mode != OffsetMode::Given) {
    // Each child against its parent, as two files (parents first: the
    // parent's clock on the root's is known), the child's map composed with
    // its parent's: t_parent = t + offset + rate (t - origin).
    for (const auto& l : spec.joints) {
      const ClockOffsetDecision dc = decideClockOffset(imus[l.parent], imus[l.child], options);
      res.clock_offsets_s[l.child] = res.clock_offsets_s[l.parent] + dc.offset_s;
      res.offset_checks[l.child] = dc.check;
      res.drifts[l.child] = dc.drift;
      to_root[l.child] =
          to_root[l.parent].after(ClockMap::of(dc.offset_s, dc.drift.rate, dc.drift.origin_s));
      for (const auto& w : dc.warnings) {
        res.warnings.push_back(names[l.parent] + "-" + names[l.child] + ": " + w);
      }
    }
  }
  for (const auto& s : imus) {
    for (const auto& w : s.warnings) res.warnings.push_back(w);
  }
  std::vector<SingleImu> rated;  // the recordings whose clock runs at another rate
  rated.reserve(S);
  std::vector<double> shift(S);
  for (std::size_t i = 0; i < S; ++i) {
    shift[i] = to_root[i].shift;
    if (to_root[i].scale == 1.0) continue;
    rated.push_back(withClockRate(*use[i], to_root[i].scale - 1.0, 0.0));
    use[i] = &rated.back();
  }
  res.trials = resampleOnOneClock(use, by_counter ? res.clock_offsets_s : shift, names, options,
                                  res.interpolated);
  return res;
}

Json chainPairJson(const ChainPairResult& r, const std::vector<std::string>& names,
                   const std::vector<std::string>& files) {
  Json v = Json::object();
  v["paired_by"] = r.paired_by;
  Json& sensors = v["sensors"];
  for (std::size_t i = 0; i < names.size(); ++i) {
    Json& e = sensors[names[i]];
    e["file"] = files[i];
    e["clock_offset_s"] = r.clock_offsets_s[i];
    if (r.offset_checks[i].estimated)
      e["clock_offset_estimate"] = clockOffsetJson(r.offset_checks[i]);
    if (i < r.drifts.size()) addClockDriftJson(e, r.drifts[i]);
    e["interpolated_samples"] = r.interpolated[i];
  }
  v["rate_hz"] = r.trials.front().rate_hz;
  v["warnings"] = r.warnings;
  return v;
}

}  // namespace jointkin
