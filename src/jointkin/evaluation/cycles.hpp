// jointkin: cycle consistency of a repetitive movement (paper section IV-B,
// Table I): the drift-free check that needs no reference. The angles are
// split into cycles at the peaks of the axis that varies most, each cycle is
// resampled to a common normalised time, and the standard deviation across
// cycles at each point measures how consistent (drift-free) the estimate is.
#pragma once

#include <string>
#include <vector>

#include "jointkin/io/angles_csv.hpp"
#include "jointkin/io/json_file.hpp"

namespace jointkin {

struct CycleOptions {
  int axis = -1;     ///< Euler axis index 0..2 for the peaks; -1 = the one that varies most
  int points = 101;  ///< samples per normalised cycle
  double min_period_s = 0.3, max_period_s = 30.0;  ///< search range of the period [s]
  double skip_s = 0.0;  ///< ignore the first seconds (e.g. the still start)
  /// The table's anatomical angles (flexion, adduction, rotation) instead of
  /// the Euler angles of q_S1S2; `axis` then indexes them.
  bool anatomical = false;
};

struct CycleStats {
  int axis = 0;
  double period_s = 0.0;           ///< from the autocorrelation
  std::vector<std::size_t> peaks;  ///< sample indices
  std::size_t cycles = 0;
  Vec3 mean_sigma_deg = Vec3::Zero();  ///< mean over the cycle of the std across cycles
  Vec3 max_sigma_deg = Vec3::Zero();   ///< max over the cycle
  std::vector<Vec3> mean_cycle_deg, sigma_cycle_deg;  ///< per normalised point
};

/// Throws EstimationError when fewer than 3 cycles are found.
CycleStats analyseCycles(const AnglesTable& angles, const CycleOptions& options = {});

/// With `anatomical` the axes are named flexion, adduction, rotation.
Json cyclesJson(const CycleStats& c, const EulerSequence& euler, bool anatomical = false);

}  // namespace jointkin
