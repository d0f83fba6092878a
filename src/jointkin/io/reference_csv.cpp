#include "jointkin/io/reference_csv.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>

#include "jointkin/error.hpp"
#include "jointkin/io/text_file.hpp"

namespace jointkin {

namespace {

/// The rows of a reference CSV whose header (line n) has been read: column
/// col[0] is t, then four columns (w, x, y, z) per body; labels name the
/// columns for messages. A missing or empty quaternion field is an
/// occluded sample; a quaternion that is not finite or near zero too.
ChainReference readBodyRows(std::istream& in, const std::string& path, long n,
                            const std::vector<std::size_t>& col,
                            const std::vector<std::string>& labels) {
  const std::size_t bodies = (col.size() - 1) / 4;
  ChainReference ref;
  ref.source = path;
  ref.q_BR.resize(bodies);
  ref.valid.resize(bodies);
  std::string line;
  std::vector<std::string_view> f;
  std::vector<double> v(col.size());
  while (nextContentLine(in, line, n, path)) {
    splitFieldViews(line, ',', f);
    for (std::size_t k = 0; k < col.size(); ++k) {
      if (col[k] >= f.size() || f[col[k]].empty()) {
        if (k == 0) throw InputError(path, n, static_cast<long>(f.size()) + 1, "truncated row");
        v[k] = std::nan("");  // missing quaternion: occluded
        continue;
      }
      const std::string_view c = f[col[k]];
      if (!parseDouble(c.data(), c.data() + c.size(), v[k])) {
        throw InputError(path, n, static_cast<long>(col[k]) + 1,
                         "column '" + labels[k] + "': not a number: '" + std::string(c) + "'");
      }
    }
    if (!std::isfinite(v[0])) {
      throw InputError(path, n, static_cast<long>(col[0]) + 1, "column 't': not finite");
    }
    if (!ref.t.empty() && !(v[0] > ref.t.back())) {
      throw InputError(path, n, static_cast<long>(col[0]) + 1, "time is not strictly increasing");
    }
    ref.t.push_back(v[0]);
    for (std::size_t b = 0; b < bodies; ++b) {
      const Quat q(v[1 + 4 * b], v[2 + 4 * b], v[3 + 4 * b], v[4 + 4 * b]);
      const bool ok = q.coeffs().allFinite() && q.norm() > 0.5;
      ref.q_BR[b].push_back(ok ? q.normalized() : Quat::Identity());
      ref.valid[b].push_back(ok ? 1 : 0);
    }
  }
  if (ref.t.empty()) throw InputError(path, n, 0, "no data rows after the header");
  return ref;
}

}  // namespace

Reference readReferenceCsv(const std::string& path) {
  std::ifstream in = openInputFile(path);
  static const char* kCols[] = {"t",    "q1_w", "q1_x", "q1_y", "q1_z",
                                "q2_w", "q2_x", "q2_y", "q2_z"};
  long n = 0;
  const std::vector<std::string> names = readHeaderFields(in, n, path);
  if (names.empty()) throw InputError(path, 0, 0, "empty file: no header");
  const std::vector<std::size_t> col =
      requiredColumns(names, {std::begin(kCols), std::end(kCols)}, path, n);
  const ChainReference bodies =
      readBodyRows(in, path, n, col, {std::begin(kCols), std::end(kCols)});
  return bodies.pair(0, 1);
}

ChainReference readChainReferenceCsv(const std::string& path) {
  std::ifstream in = openInputFile(path);
  long n = 0;
  const std::vector<std::string> header = readHeaderFields(in, n, path);
  if (header.empty()) throw InputError(path, 0, 0, "empty file: no header");
  std::vector<std::string> bodies, labels = {"t"};
  const std::string w = "_q_w";
  for (const std::string& h : header) {
    if (h.size() > w.size() && h.compare(h.size() - w.size(), w.size(), w) == 0) {
      const std::string body = h.substr(0, h.size() - w.size());
      if (std::find(bodies.begin(), bodies.end(), body) != bodies.end()) {
        throw InputError(path, n, 0, "column '" + h + "' appears twice in the header");
      }
      bodies.push_back(body);
      for (const char* c : {"_q_w", "_q_x", "_q_y", "_q_z"}) labels.push_back(body + c);
    }
  }
  if (bodies.empty()) {
    throw InputError(path, n, 0,
                     "no reference body in the header: a chain's reference has NAME_q_w, "
                     "NAME_q_x, NAME_q_y, NAME_q_z per sensor (docs/conventions.md)");
  }
  std::vector<const char*> need;
  for (const std::string& l : labels) need.push_back(l.c_str());
  const std::vector<std::size_t> col = requiredColumns(header, need, path, n);
  ChainReference ref = readBodyRows(in, path, n, col, labels);
  ref.names = std::move(bodies);
  return ref;
}

std::size_t ChainReference::find(const std::string& name) const {
  return static_cast<std::size_t>(std::find(names.begin(), names.end(), name) - names.begin());
}

std::optional<std::pair<std::size_t, std::size_t>> ChainReference::findJoint(
    const std::string& joint) const {
  for (std::size_t a = 0; a < names.size(); ++a) {
    const std::string& p = names[a];
    if (joint.size() > p.size() + 1 && joint.compare(0, p.size() + 1, p + "-") == 0) {
      const std::size_t b = find(joint.substr(p.size() + 1));
      if (b < names.size() && b != a) return std::make_pair(a, b);
    }
  }
  return std::nullopt;
}

Reference ChainReference::pair(std::size_t a, std::size_t b) const {
  Reference r;
  r.source = source;
  r.t = t;
  r.q_BR1 = q_BR.at(a);
  r.q_BR2 = q_BR.at(b);
  r.valid.resize(t.size());
  for (std::size_t k = 0; k < t.size(); ++k) {
    r.valid[k] = valid[a][k] && valid[b][k];
    if (!r.valid[k]) r.q_BR1[k] = r.q_BR2[k] = Quat::Identity();
  }
  return r;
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
