// jointkin: the JSON summary of a trial and its checks (`jointkin info`).
#pragma once

#include "jointkin/io/json_file.hpp"
#include "jointkin/model/sampling.hpp"
#include "jointkin/model/trial_check.hpp"

namespace jointkin {

/// The JSON summary of `jointkin info` (with each channel's sampling).
Json trialSummaryJson(const ImuTrial& trial, const TrialCheck& check);

/// "sampling": per channel (acc1, gyr1, acc2, gyr2) its kind ("native",
/// "linear", "hold"), native rate [Hz] and flat fraction (model/sampling.hpp).
Json samplingJson(const TrialSampling& s);

}  // namespace jointkin
