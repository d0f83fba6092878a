// jointkin: small statistics shared by the library.
#pragma once

#include <algorithm>
#include <cstddef>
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

/// The p-quantile of v (0 <= p <= 1): the element at index floor(p (n - 1))
/// in sorted order; 0 for an empty v. Takes a copy, which it partly reorders.
inline double quantile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  const auto k = static_cast<std::size_t>(p * static_cast<double>(v.size() - 1));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

}  // namespace jointkin
