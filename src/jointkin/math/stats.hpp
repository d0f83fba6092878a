// jointkin: small statistics shared by the library.
#pragma once

#include <algorithm>
#include <vector>

namespace jointkin {

/// The median of v (the upper one of an even count: v[n/2] in sorted order);
/// 0 for an empty v. Takes a copy, which it partly reorders.
inline double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const auto mid = v.begin() + static_cast<long>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

}  // namespace jointkin
