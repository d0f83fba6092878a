#include "jointkin/io/reference_csv.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>

#include "jointkin/error.hpp"
#include "jointkin/io/text_file.hpp"

namespace jointkin {

Reference readReferenceCsv(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, 0, 0, "cannot open file");
  static const char* kCols[] = {"t",    "q1_w", "q1_x", "q1_y", "q1_z",
                                "q2_w", "q2_x", "q2_y", "q2_z"};
  long n = 0;
  const std::vector<std::string> names = readHeaderFields(in, n, path);
  std::string line;
  if (names.empty()) throw InputError(path, 0, 0, "empty file: no header");
  const std::vector<std::size_t> col =
      requiredColumns(names, {std::begin(kCols), std::end(kCols)}, path, n);
  Reference ref;
  ref.source = path;
  std::vector<std::string_view> f;
  while (nextContentLine(in, line, n, path)) {
    splitFieldViews(line, ',', f);
    double v[9];
    for (int k = 0; k < 9; ++k) {
      if (col[k] >= f.size() || f[col[k]].empty()) {
        if (k == 0) throw InputError(path, n, static_cast<long>(f.size()) + 1, "truncated row");
        v[k] = std::nan("");  // missing quaternion: occluded
        continue;
      }
      const std::string_view c = f[col[k]];
      if (!parseDouble(c.data(), c.data() + c.size(), v[k])) {
        throw InputError(
            path, n, static_cast<long>(col[k]) + 1,
            std::string("column '") + kCols[k] + "': not a number: '" + std::string(c) + "'");
      }
    }
    if (!std::isfinite(v[0])) {
      throw InputError(path, n, static_cast<long>(col[0]) + 1, "column 't': not finite");
    }
    if (!ref.t.empty() && !(v[0] > ref.t.back())) {
      throw InputError(path, n, static_cast<long>(col[0]) + 1, "time is not strictly increasing");
    }
    const Quat q1(v[1], v[2], v[3], v[4]), q2(v[5], v[6], v[7], v[8]);
    const bool ok =
        q1.coeffs().allFinite() && q2.coeffs().allFinite() && q1.norm() > 0.5 && q2.norm() > 0.5;
    ref.t.push_back(v[0]);
    ref.q_BR1.push_back(ok ? q1.normalized() : Quat::Identity());
    ref.q_BR2.push_back(ok ? q2.normalized() : Quat::Identity());
    ref.valid.push_back(ok ? 1 : 0);
  }
  if (ref.t.empty()) throw InputError(path, n, 0, "no data rows after the header");
  return ref;
}

std::vector<Quat> referenceRelativeAt(const Reference& ref, const std::vector<double>& t,
                                      std::vector<char>& valid) {
  std::vector<Quat> out(t.size(), Quat::Identity());
  valid.assign(t.size(), 0);
  if (ref.size() < 2) return out;
  const double dt_ref = (ref.t.back() - ref.t.front()) / static_cast<double>(ref.size() - 1);
  const double dt_est =
      t.size() > 1 ? (t.back() - t.front()) / static_cast<double>(t.size() - 1) : dt_ref;
  const bool same_rate = std::abs(dt_est - dt_ref) <= 0.01 * dt_ref;
  for (std::size_t i = 0; i < t.size(); ++i) {
    const auto it = std::lower_bound(ref.t.begin(), ref.t.end(), t[i]);
    const std::size_t hi = static_cast<std::size_t>(it - ref.t.begin());
    if (same_rate) {
      std::size_t best = hi;
      if (hi == ref.size() || (hi > 0 && t[i] - ref.t[hi - 1] < ref.t[hi] - t[i])) best = hi - 1;
      if (best >= ref.size() || std::abs(ref.t[best] - t[i]) > 0.5 * dt_ref || !ref.valid[best]) {
        continue;
      }
      out[i] = ref.q_BR1[best].conjugate() * ref.q_BR2[best];
      valid[i] = 1;
    } else {
      if (hi == 0 || hi >= ref.size() || !ref.valid[hi] || !ref.valid[hi - 1]) continue;
      const double w = (t[i] - ref.t[hi - 1]) / (ref.t[hi] - ref.t[hi - 1]);
      const Quat a = ref.q_BR1[hi - 1].conjugate() * ref.q_BR2[hi - 1];
      const Quat b = ref.q_BR1[hi].conjugate() * ref.q_BR2[hi];
      out[i] = a.slerp(w, b);
      valid[i] = 1;
    }
  }
  return out;
}

}  // namespace jointkin
