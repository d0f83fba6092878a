// jointkin: strapdown integration of gyroscope samples.
#pragma once

#include <vector>

#include "jointkin/math/quaternion.hpp"

namespace jointkin {

/// Rotation vector [rad] of one step from the rates at the step's ends:
///   phi = dt/2 (w_a + w_b) + dt^2/12 (w_a x w_b)
/// (trapezoid plus the coning term of the Magnus series; the paper's eq. 2
/// uses dt * w_a, which lags half a sample).
inline Vec3 stepRotation(const Vec3& w_a, const Vec3& w_b, double dt) {
  return 0.5 * dt * (w_a + w_b) + (dt * dt / 12.0) * w_a.cross(w_b);
}

/// q_GS[k] for all samples: q[0] = q0, q[k] = q[k-1] exp(stepRotation(...)),
/// with the (bias-corrected) body rates gyr[:, k] - bias [rad/s].
std::vector<Quat> integrateGyro(const Eigen::Matrix3Xd& gyr, double dt, const Quat& q0,
                                const Vec3& bias = Vec3::Zero());

}  // namespace jointkin
