// jointkin: one chain trial from one recording per sensor (`smooth|filter
// --imu NAME=FILE ...`): the two-sensor pairing (pair.hpp, clock_offset.hpp)
// along the chain's joints.
//   - by packet counter when every joint's two files share one (pair_by),
//     else by time stamps;
//   - time stamps: each child's clock offset is found against its parent's
//     recording as for two files (the joint-centre criterion holds between
//     adjacent segments only) and summed down the tree, so every recording
//     is on the root's clock;
//   - then the span all recordings cover, resampled to one rate (default
//     the lowest), dropouts as for two files.
#pragma once

#include <string>
#include <vector>

#include "jointkin/io/json_file.hpp"
#include "jointkin/model/chain_trial.hpp"
#include "jointkin/pairing/pair.hpp"

namespace jointkin {

struct ChainPairResult {
  std::vector<ChainTrial> trials;       ///< one, or the pieces between long gaps
  std::vector<double> clock_offsets_s;  ///< per sensor: added to its times (the root: 0)
  std::vector<ClockOffsetCheck>
      offset_checks;                      ///< per sensor: its joint's estimate (the root: none)
  /// per sensor: its clock against its parent's (PairOptions::clock_drift;
  /// the offset at the drift's origin is the joint's share of clock_offsets_s)
  std::vector<ClockDrift> drifts;
  std::vector<std::size_t> interpolated;  ///< per sensor: samples filled in
  std::string paired_by = "time stamps";  ///< or "packet counter"
  std::vector<std::string> warnings;
};

/// Throws InputError for pairing options a chain does not take (a given
/// clock offset other than 0); pairChainRecordings checks them too.
void checkChainPairOptions(const PairOptions& options);

/// `imus` and `names` per sensor; `spec` the joints (parents first; a
/// ChainSpec over `names`). A given clock offset (OffsetMode::Given) other
/// than 0 is refused: a chain's offsets are per joint.
ChainPairResult pairChainRecordings(const std::vector<SingleImu>& imus,
                                    const std::vector<std::string>& names, const ChainSpec& spec,
                                    const PairOptions& options);

/// The pairing facts for the chain report: per sensor its file, clock offset
/// and estimate, interpolated samples; how the files were matched.
Json chainPairJson(const ChainPairResult& result, const std::vector<std::string>& names,
                   const std::vector<std::string>& files);

}  // namespace jointkin
