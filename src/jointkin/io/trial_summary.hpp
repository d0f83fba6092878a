// jointkin: the JSON summary of a trial and its checks (`jointkin info`).
#pragma once

#include "jointkin/io/json_file.hpp"
#include "jointkin/model/trial_check.hpp"

namespace jointkin {

/// The JSON summary of `jointkin info`.
Json trialSummaryJson(const ImuTrial& trial, const TrialCheck& check);

}  // namespace jointkin
