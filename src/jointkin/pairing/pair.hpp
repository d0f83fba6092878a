// jointkin: pairing two per-sensor recordings into one trial (`jointkin
// pair`, `--imu1/--imu2`):
//   - by packet counter when both files share one (pair_by), else by time
//     stamps with a clock offset of sensor 2 added to its times (given, or
//     estimated, and then with sensor 2's clock rate where it drifts:
//     pairing/clock_offset.hpp);
//   - only the overlapping span is kept, resampled (linear) to a common rate
//     (default: the lower of the two; sensor 1's when they agree within 1 %,
//     on its samples);
//   - dropouts of at most max_gap samples are interpolated and counted;
//     longer ones are an error naming the file and line, or, with
//     split_at_gaps, split the output into separate trials.
#pragma once

#include <string>
#include <vector>

#include "jointkin/io/imu_csv.hpp"
#include "jointkin/io/json_file.hpp"
#include "jointkin/model/chain_trial.hpp"
#include "jointkin/model/imu_trial.hpp"

namespace jointkin {

/// How the samples of the two files are matched.
enum class PairBy {
  Auto,     ///< packet counter when both files are MT Manager exports with overlapping
            ///< counters (one recording of one Xsens system), else time stamps
  Time,     ///< time stamps (+ clock offset)
  Counter,  ///< packet counter: equal counters were sampled together
};

/// Where sensor 2's clock offset comes from (time-stamp pairing).
enum class OffsetMode {
  Auto,      ///< estimate; files that overlap in time are taken to share a clock and keep
             ///< offset 0 unless the estimate differs by more than 1.5 samples; files that
             ///< do not overlap are aligned by the estimate
  Estimate,  ///< always apply the estimate
  Given,     ///< clock_offset_s
};

struct PairOptions {
  double rate_hz = 0.0;         ///< common rate [Hz]; 0 = the lower of the two
  int max_gap = 3;              ///< dropouts of at most this many samples are interpolated
  bool split_at_gaps = false;   ///< longer dropouts split the trial instead of failing
  double clock_offset_s = 0.0;  ///< added to sensor 2's time stamps [s] (pairImus uses it as is)
  PairBy pair_by = PairBy::Auto;
  OffsetMode offset_mode = OffsetMode::Given;
  double max_offset_s = 1.0;  ///< estimation searches nominal +- this [s]
  /// With an estimated offset: estimate it again at the recording's end and,
  /// where the two differ, correct sensor 2's clock for the rate at which it
  /// runs against sensor 1's (clock_offset.hpp). Two free-running clocks
  /// drift apart by their crystals' tolerance, tens of ppm.
  bool clock_drift = true;
};

/// The clock-offset estimate (pairing/clock_offset.hpp), when one was made.
struct ClockOffsetCheck {
  bool estimated = false;
  bool applied = false;     ///< the estimate is the offset used
  double estimate_s = 0.0;  ///< add to sensor 2's times
  double nominal_s = 0.0;   ///< centre of the search
  double residual = 0.0;    ///< joint-centre residual RMS at the estimate [m/s^2]
  double sharpness = 0.0;   ///< best residual away from the estimate / at it (>1)
  bool reliable = false;
  double window_center_s = 0.0;  ///< middle of the window scored (sensor 1's clock)
};

/// A clock on another: t -> scale t + shift.
struct ClockMap {
  double scale = 1.0, shift = 0.0;
  /// t -> t + offset + rate (t - origin)
  static ClockMap of(double offset, double rate, double origin) {
    return {1.0 + rate, offset - rate * origin};
  }
  /// This map after `inner` (inner's clock -> this one's target).
  ClockMap after(const ClockMap& inner) const {
    return {scale * inner.scale, scale * inner.shift + shift};
  }
};

/// Sensor 2's clock against sensor 1's: a time t2 of sensor 2 is
/// t2 + offset + rate (t2 - origin_s) on sensor 1's clock (PairResult's
/// clock_offset_s is the offset).
struct ClockDrift {
  double rate = 0.0;      ///< dimensionless (1e-6 = 1 ppm); 0 = none found or applied
  double origin_s = 0.0;  ///< on sensor 2's clock, where the offset holds
  ClockOffsetCheck end;   ///< the offset estimated at the recording's end
  int windows = 0;        ///< offsets estimated for the line
  double fit_rms_s = 0.0; ///< their RMS off it [s]
};

struct PairResult {
  std::vector<ImuTrial> trials;           ///< one, or the pieces between long gaps
  double clock_offset_s = 0.0;            ///< t2 + offset = t1 on the common clock
  std::string paired_by = "time stamps";  ///< or "packet counter"
  ClockOffsetCheck offset_check;
  ClockDrift drift;  ///< sensor 2's clock rate against sensor 1's (PairOptions::clock_drift)
  std::size_t interpolated1 = 0, interpolated2 = 0;  ///< samples filled in
  std::vector<std::string> warnings;
};

/// Whether pairImus matches the two by packet counter (options.pair_by, and
/// for Auto: both MT Manager exports with overlapping counters).
bool pairsByCounter(const SingleImu& imu1, const SingleImu& imu2, const PairOptions& options);

PairResult pairImus(const SingleImu& imu1, const SingleImu& imu2, const PairOptions& options = {});

/// Replaces the recordings' times by counter / rate (one rate for all: the
/// stated or the time stamps'; InputError when they differ by more than 1 %
/// or a file has no counter).
void timesFromCounters(const std::vector<SingleImu*>& imus);

/// The resampling of pairImus for any number of recordings: recording i's
/// times plus offsets[i] on one clock; dropouts of at most max_gap samples
/// interpolated (counted in `interpolated`, per recording), longer ones an
/// error naming the file and line or, with split_at_gaps, piece boundaries;
/// the span all of them cover, at options.rate_hz (0 = the lowest rate),
/// linear interpolation; times on the first recording's clock from its first
/// sample (the grid on its samples where the rates agree). One ChainTrial
/// (sensors `names`) per piece of at least 20 samples.
std::vector<ChainTrial> resampleOnOneClock(const std::vector<const SingleImu*>& imus,
                                           const std::vector<double>& offsets,
                                           const std::vector<std::string>& names,
                                           const PairOptions& options,
                                           std::vector<std::size_t>& interpolated);

/// A clock-offset estimate for reports ("clock_offset_estimate").
Json clockOffsetJson(const ClockOffsetCheck& check);
/// The clock-drift facts for reports: clock_rate_ppm, clock_rate_origin_s and
/// the end's estimate ("clock_offset_end_estimate") into `v`.
void addClockDriftJson(Json& v, const ClockDrift& drift);
/// A copy of `s` with its times t moved to t + rate (t - origin_s).
SingleImu withClockRate(const SingleImu& s, double rate, double origin_s);
/// The pairing's report (docs/conventions.md): the files, how they were
/// matched, the clock offset and its estimate, the interpolated samples.
Json pairJson(const PairResult& result, const std::string& imu1, const std::string& imu2);

}  // namespace jointkin
