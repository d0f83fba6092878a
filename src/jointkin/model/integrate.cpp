#include "jointkin/model/integrate.hpp"

namespace jointkin {

std::vector<Quat> integrateGyro(const Eigen::Matrix3Xd& gyr, double dt, const Quat& q0,
                                const Vec3& bias) {
  const auto n = static_cast<std::size_t>(gyr.cols());
  std::vector<Quat> q(n);
  if (n == 0) return q;
  q[0] = q0.normalized();
  for (std::size_t k = 1; k < n; ++k) {
    const auto c = static_cast<Eigen::Index>(k);
    const Vec3 wa = gyr.col(c - 1) - bias, wb = gyr.col(c) - bias;
    q[k] = (q[k - 1] * quatExp(stepRotation(wa, wb, dt))).normalized();
  }
  return q;
}

}  // namespace jointkin
