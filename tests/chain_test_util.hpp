// jointkin tests: helpers of the chain tests (test_chain.cpp, test_chain_filter.cpp).
#pragma once

#include <algorithm>
#include <cmath>
#include <vector>

#include "jointkin/model/chain_trial.hpp"
#include "jointkin/simulate/simulator.hpp"
#include "test_util.hpp"

namespace jointkin::test {

/// RMS angle error of joint j's relative orientations against the limb's truth from sample `from` [deg].
inline double rmsDeg(const std::vector<Quat>& est, const sim::LimbSimulation& s, std::size_t j,
                     std::size_t from) {
  double sum = 0.0;
  for (std::size_t k = from; k < est.size(); ++k) {
    const double e = angleDeg(est[k], s.relative(j, k));
    sum += e * e;
  }
  return std::sqrt(sum / static_cast<double>(est.size() - from));
}

/// A two-sensor trial as a chain trial of "thigh" and "shank".
inline ChainTrial twoSensorChain(const ImuTrial& t) {
  ChainTrial c;
  c.source = t.source;
  c.names = {"thigh", "shank"};
  c.t = t.t;
  c.rate_hz = t.rate_hz;
  c.acc = {t.acc1, t.acc2};
  c.gyr = {t.gyr1, t.gyr2};
  return c;
}

}  // namespace jointkin::test
