// jointkin: the in-memory two-IMU trial.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "jointkin/math/quaternion.hpp"

namespace jointkin {

/// Two IMUs sampled together at a uniform rate. Sensor 1 is on the proximal
/// segment (S1, e.g. thigh), sensor 2 on the distal one (S2, e.g. shank).
/// Column k of each 3xN matrix is sample k, in that sensor's own frame.
struct ImuTrial {
  std::string source;           ///< file name, for messages
  std::vector<double> t;        ///< time [s], strictly increasing, uniform
  Eigen::Matrix3Xd acc1, gyr1;  ///< S1 specific force [m/s^2], angular rate [rad/s]
  Eigen::Matrix3Xd acc2, gyr2;  ///< S2 specific force [m/s^2], angular rate [rad/s]
  double rate_hz = 0.0;         ///< sampling rate [Hz] (from the median time step)

  std::size_t size() const { return t.size(); }
  double dt() const { return 1.0 / rate_hz; }
  double duration() const { return t.empty() ? 0.0 : t.back() - t.front(); }

  /// Samples [begin, end) as a trial of their own.
  ImuTrial slice(std::size_t begin, std::size_t end) const {
    ImuTrial out;
    out.source = source;
    out.rate_hz = rate_hz;
    out.t.assign(t.begin() + static_cast<long>(begin), t.begin() + static_cast<long>(end));
    const auto b = static_cast<Eigen::Index>(begin), n = static_cast<Eigen::Index>(end - begin);
    out.acc1 = acc1.middleCols(b, n);
    out.gyr1 = gyr1.middleCols(b, n);
    out.acc2 = acc2.middleCols(b, n);
    out.gyr2 = gyr2.middleCols(b, n);
    return out;
  }

  /// Every m-th sample (from the first), at rate / m; no low-pass.
  ImuTrial everyNth(std::size_t m) const {
    ImuTrial out;
    out.source = source;
    out.rate_hz = rate_hz / static_cast<double>(m);
    const std::size_t n = m == 0 ? 0 : (t.size() + m - 1) / m;
    out.resize(n);
    for (std::size_t k = 0; k < n; ++k) {
      const auto i = static_cast<Eigen::Index>(k * m), c = static_cast<Eigen::Index>(k);
      out.t[k] = t[k * m];
      out.acc1.col(c) = acc1.col(i);
      out.gyr1.col(c) = gyr1.col(i);
      out.acc2.col(c) = acc2.col(i);
      out.gyr2.col(c) = gyr2.col(i);
    }
    return out;
  }

  /// Sets the number of samples; the contents are undefined afterwards.
  void resize(std::size_t n) {
    t.resize(n);
    acc1.resize(3, static_cast<Eigen::Index>(n));
    gyr1.resize(3, static_cast<Eigen::Index>(n));
    acc2.resize(3, static_cast<Eigen::Index>(n));
    gyr2.resize(3, static_cast<Eigen::Index>(n));
  }
};

/// What a reader noticed without failing (e.g. the number of samples
/// filled in by resampling).
struct TrialReadInfo {
  std::size_t resampled_gaps = 0;  ///< time steps outside tolerance that were resampled
  std::size_t comment_lines = 0;
};

/// One row of a trial, in SI units.
struct TrialRow {
  double t = 0.0;
  Vec3 acc1, gyr1, acc2, gyr2;
  long line = 0;  ///< line in the input
};

/// The rows as a trial (rate_hz as given; 0 = not known yet).
ImuTrial trialFromRows(const std::vector<TrialRow>& rows, const std::string& source,
                       double rate_hz = 0.0);

}  // namespace jointkin
