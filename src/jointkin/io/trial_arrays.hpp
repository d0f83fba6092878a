// jointkin: a trial from arrays (jointkin.hpp's trialFromArrays, the Python
// module's smooth/filter on numpy arrays).
#pragma once

#include <cstddef>
#include <string>

#include "jointkin/io/trial_csv.hpp"
#include "jointkin/io/trial_stream.hpp"

namespace jointkin {

/// Sampling rates trialFromArrays accepts without time stamps [Hz].
inline constexpr double kMinArrayRate = 1.0, kMaxArrayRate = 1e5;

/// A trial from arrays. Each of acc1, gyr1, acc2, gyr2 holds n samples of
/// (x, y, z) one after another (row-major n x 3, as a C-contiguous numpy
/// array), in m/s^2 and rad/s, in the sensor's own frame; sensor 1 is on the
/// proximal segment. `t` holds n time stamps [s] (strictly increasing,
/// uniform within read.time_tolerance, or read.resample), or is null for
/// samples at t0 + k / rate_hz. Values are checked as the CSV reader checks
/// them (finite, within the sensors' physical range) and units converted
/// from read.acc_unit / read.gyr_unit. Throws InputError naming `source`, the
/// sample (as "line" k + 1) and the array.
ImuTrial trialFromArrays(const double* acc1, const double* gyr1, const double* acc2,
                         const double* gyr2, std::size_t n, double rate_hz,
                         const double* t = nullptr, double t0 = 0.0,
                         const std::string& source = "<arrays>",
                         const TrialReadOptions& read = {});

/// One sample from arrays of (x, y, z) each, checked and converted as
/// trialFromArrays does; `line` names the sample in messages.
TrialRow rowFromArrays(double t, const double* acc1, const double* gyr1, const double* acc2,
                       const double* gyr2, long line, const std::string& source = "<arrays>",
                       const TrialReadOptions& read = {});

}  // namespace jointkin
