#include "jointkin/math/euler.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>

#include "jointkin/error.hpp"

namespace jointkin {

EulerSequence EulerSequence::parse(const std::string& name) {
  if (name.size() == 3) {
    EulerSequence seq;
    bool ok = true;
    for (int i = 0; i < 3; ++i) {
      const char c = static_cast<char>(std::tolower(static_cast<unsigned char>(name[i])));
      if (c < 'x' || c > 'z') ok = false;
      seq.axes[i] = c - 'x';
    }
    if (ok && seq.axes[0] != seq.axes[1] && seq.axes[1] != seq.axes[2] &&
        seq.axes[0] != seq.axes[2]) {
      return seq;
    }
  }
  throw InputError::badSetting(
      Setting::EulerSequence,
      "unknown Euler sequence '" + name + "' (use one of xyz, xzy, yxz, yzx, zxy, zyx)");
}

std::string EulerSequence::name() const {
  std::string s;
  for (int a : axes) s += static_cast<char>('x' + a);
  return s;
}

Vec3 eulerFromRotation(const Mat3& R, const EulerSequence& seq) {
  const int i = seq.axes[0], j = seq.axes[1], k = seq.axes[2];
  // Cyclic sequences (xyz, yzx, zxy) have parity +1, the others -1.
  const double s = ((j - i + 3) % 3 == 1) ? 1.0 : -1.0;
  const double sb = std::clamp(s * R(i, k), -1.0, 1.0);
  return Vec3(std::atan2(-s * R(j, k), R(k, k)), std::asin(sb), std::atan2(-s * R(i, j), R(i, i)));
}

Mat3 rotationFromEuler(const Vec3& angles, const EulerSequence& seq) {
  Mat3 R = Mat3::Identity();
  for (int n = 0; n < 3; ++n) {
    R = R * Eigen::AngleAxisd(angles[n], Vec3::Unit(seq.axes[n])).toRotationMatrix();
  }
  return R;
}

}  // namespace jointkin
