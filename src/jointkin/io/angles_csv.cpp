#include "jointkin/io/angles_csv.hpp"

#include <cmath>
#include <fstream>

#include "jointkin/error.hpp"
#include "jointkin/io/output_file.hpp"
#include "jointkin/io/text_file.hpp"

namespace jointkin {

std::string quaternionProblem(const Quat& q) {
  const double n = q.norm();
  if (!std::isfinite(n)) return "the quaternion is not finite (NaN or inf)";
  if (std::abs(n - 1.0) > 0.1) return "not a unit quaternion (norm " + shortNumber(n) + ")";
  return "";
}

namespace {
std::string anatomicalColumn(int k) { return std::string(kAnatomicalAxes[k]) + "_deg"; }
}

std::string anglesCsvHeader(const EulerSequence& euler, bool sigma, bool anatomical,
                            bool anatomical_sigma) {
  std::string out = "t,q_w,q_x,q_y,q_z";
  for (int a : euler.axes) out += std::string(",angle_") + char('x' + a) + "_deg";
  if (sigma) {
    for (int a : euler.axes) out += std::string(",sigma_") + char('x' + a) + "_deg";
  }
  if (anatomical) {
    for (int k = 0; k < 3; ++k) out += "," + anatomicalColumn(k);
    if (anatomical_sigma) {
      for (int k = 0; k < 3; ++k) out += ",sigma_" + anatomicalColumn(k);
    }
  }
  return out + '\n';
}

void appendAnglesCsvRow(std::string& out, double t, const Quat& q_S1S2, const EulerSequence& euler,
                        const Vec3* sigma_rad, const Vec3* anatomical_deg,
                        const Vec3* anatomical_sigma_deg) {
  const Quat q = positiveW(q_S1S2.normalized());
  const Vec3 e = eulerDegrees(q, euler);
  appendNumber(out, t, 12);
  for (double c : quatToWxyz(q)) {
    out += ',';
    appendNumber(out, c, 10);
  }
  for (int k = 0; k < 3; ++k) {
    out += ',';
    appendNumber(out, e[k], 10);
  }
  if (sigma_rad) {
    // In the sequence's axis order, like the angle columns.
    for (int a : euler.axes) {
      out += ',';
      appendNumber(out, (*sigma_rad)[a] * kDegPerRad, 6);
    }
  }
  for (const Vec3* v : {anatomical_deg, anatomical_sigma_deg}) {
    if (!v) continue;
    for (int k = 0; k < 3; ++k) {
      out += ',';
      appendNumber(out, (*v)[k] + 0.0, v == anatomical_deg ? 10 : 6);
    }
  }
  out += '\n';
}

std::string formatAnglesCsv(const AnglesTable& table) {
  std::string out;
  out.reserve(table.t.size() * 130 + 128);
  const bool sigma = !table.sigma_rad.empty();
  const bool anat = !table.anatomical_deg.empty(), anat_sigma = !table.anatomical_sigma_deg.empty();
  out += anglesCsvHeader(table.euler, sigma, anat, anat && anat_sigma);
  for (std::size_t i = 0; i < table.t.size(); ++i) {
    appendAnglesCsvRow(out, table.t[i], table.q_S1S2[i], table.euler,
                       sigma ? &table.sigma_rad[i] : nullptr,
                       anat ? &table.anatomical_deg[i] : nullptr,
                       anat && anat_sigma ? &table.anatomical_sigma_deg[i] : nullptr);
  }
  return out;
}

void writeAnglesCsv(const std::string& path, const AnglesTable& table) {
  writeFileAtomically(path, formatAnglesCsv(table));
}

AnglesTable readAnglesCsv(const std::string& path) {
  std::ifstream in = openInputFile(path);
  long n = 0;
  const std::vector<std::string> names = readHeaderFields(in, n, path);
  std::string line;
  if (names.empty()) throw InputError(path, 0, 0, "empty file: no header");
  const std::vector<const char*> need = {"t", "q_w", "q_x", "q_y", "q_z"};
  const std::vector<std::size_t> idx = requiredColumns(names, need, path, n);
  const std::string anat_names[3] = {anatomicalColumn(0), anatomicalColumn(1), anatomicalColumn(2)};
  int anat[3] = {-1, -1, -1};
  for (int k = 0; k < 3; ++k) {
    for (std::size_t j = 0; j < names.size(); ++j) {
      if (names[j] == anat_names[k]) anat[k] = static_cast<int>(j);
    }
  }
  const bool has_anat = anat[0] >= 0 && anat[1] >= 0 && anat[2] >= 0;
  AnglesTable table;
  std::vector<std::string_view> f;
  while (nextContentLine(in, line, n, path)) {
    splitFieldViews(line, ',', f);
    double v[5];
    for (int k = 0; k < 5; ++k) {
      const auto j = static_cast<std::size_t>(idx[k]);
      if (j >= f.size()) {
        throw InputError(path, n, static_cast<long>(f.size()) + 1, "truncated row");
      }
      v[k] = parseFiniteCell(f[j].data(), f[j].data() + f[j].size(), need[k], path, n,
                             static_cast<long>(j) + 1);
    }
    table.t.push_back(v[0]);
    const Quat q(v[1], v[2], v[3], v[4]);
    if (const std::string why = quaternionProblem(q); !why.empty()) {
      throw InputError(path, n, static_cast<long>(idx[1]) + 1, why);
    }
    table.q_S1S2.push_back(q.normalized());
    if (has_anat) {
      Vec3 a;
      for (int k = 0; k < 3; ++k) {
        const auto j = static_cast<std::size_t>(anat[k]);
        if (j >= f.size()) throw InputError(path, n, static_cast<long>(f.size()) + 1, "truncated row");
        a[k] = parseFiniteCell(f[j].data(), f[j].data() + f[j].size(), anat_names[k], path, n,
                               static_cast<long>(j) + 1);
      }
      table.anatomical_deg.push_back(a);
    }
  }
  if (table.t.empty()) throw InputError(path, n, 0, "no data rows after the header");
  return table;
}

}  // namespace jointkin
