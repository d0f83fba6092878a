// jointkin: the period of a repetitive signal from its autocorrelation.
#pragma once

#include <algorithm>
#include <cstddef>
#include <vector>

namespace jointkin {

/// The period of `s` (mean removed by the caller) in samples, searched over
/// lags [min_lag, max_lag]: the first local maximum of the autocorrelation
/// within 90 % of the largest one (multiples of the period peak almost as
/// high). 0 when there is no positive local maximum.
inline std::size_t repetitionPeriod(const std::vector<double>& s, std::size_t min_lag,
                                    std::size_t max_lag) {
  const std::size_t n = s.size();
  max_lag = std::min(max_lag, n / 2);
  std::vector<double> acf(max_lag + 2, 0.0);
  for (std::size_t L = 0; L <= max_lag + 1 && L < n; ++L) {  // from 0: edges need neighbours
    double sum = 0;
    for (std::size_t k = 0; k + L < n; ++k) sum += s[k] * s[k + L];
    acf[L] = sum / static_cast<double>(n - L);
  }
  std::vector<std::size_t> maxima;
  double top = 0.0;
  for (std::size_t L = std::max<std::size_t>(min_lag, 1); L <= max_lag && L + 1 < acf.size(); ++L) {
    if (acf[L] > acf[L - 1] && acf[L] >= acf[L + 1] && acf[L] > 0) {
      maxima.push_back(L);
      top = std::max(top, acf[L]);
    }
  }
  for (std::size_t L : maxima) {
    if (acf[L] >= 0.9 * top) return L;
  }
  return 0;
}

}  // namespace jointkin
