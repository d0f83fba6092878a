// jointkin: a starting orientation for both sensors.
//
// Tilt: at rest each accelerometer reads +g "up", so q_GSi(0) rotates the
// mean specific force of the still start onto +z of G (heading 0).
// Relative heading: the link (paper eq. 4) must hold in G. The gyros are
// integrated over the first seconds of motion from the tilted starts, and
// the rotation C that best maps R_GS2 a_jc,2 onto R_GS1 a_jc,1 in the least-
// squares sense (Kabsch / Horn's closed form, via an SVD) is applied to
// sensor 2: q_GS2(0) <- C q_GS2(0). Over a short window gyro drift is small,
// so this lands within a few degrees and the estimators start in the basin
// of the right solution instead of a 180-degree mirror.
#pragma once

#include <optional>

#include "jointkin/estimation/link_model.hpp"

namespace jointkin {

struct InitialAlignment {
  Quat q_GS1, q_GS2;                              ///< at sample 0
  std::size_t first_sample = 0, last_sample = 0;  ///< window used for the heading
  double residual_rms = 0.0;  ///< link residual RMS in that window after alignment [m/s^2]
};

/// Kabsch / Horn: the rotation C maximising sum u1^T C u2, from
/// B = sum u1 u2^T (C = U diag(1, 1, det(U V^T)) V^T of the SVD B = U S V^T).
/// `second_ratio` (may be null): S_2 / S_1, how far the pairs span more than
/// one direction (near 0: all along one axis, the rotation about it is free).
Mat3 kabschRotation(const Mat3& B, double* second_ratio = nullptr);

/// Rotation taking "acc" (specific force at rest, sensor frame) onto +z.
Quat tiltFromGravity(const Vec3& acc);

/// `still`: the initial still period (none: the mean of the first second).
/// `window_s`: length of motion used for the relative heading [s].
InitialAlignment initialAlignment(const ImuTrial& trial, const LinkInputs& in,
                                  const std::optional<StillStats>& still, double window_s = 30.0);

}  // namespace jointkin
