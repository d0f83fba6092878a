#include "jointkin/io/json_file.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <limits>
#include <sstream>

#include "jointkin/error.hpp"
#include "jointkin/io/text_file.hpp"

namespace jointkin::json {

namespace {

// 1-based line and column of byte offset `pos` (nlohmann reports bytes read,
// the offending one included).
void lineColumn(const std::string& text, std::size_t pos, long& line, long& col) {
  pos = std::min(pos, text.size());
  const auto begin = text.begin(), at = text.begin() + static_cast<std::ptrdiff_t>(pos);
  line = 1 + static_cast<long>(std::count(begin, at, '\n'));
  const auto nl = pos == 0 ? std::string::npos : text.rfind('\n', pos - 1);
  col = static_cast<long>(pos - (nl == std::string::npos ? 0 : nl + 1)) + 1;
}

// nlohmann's what(): "[json.exception.parse_error.101] parse error at line 3,
// column 7: syntax error while parsing object separator - ..."; keep the reason.
std::string reason(const std::string& what) {
  std::string r = what;
  if (const auto b = r.find("] "); b != std::string::npos) r = r.substr(b + 2);
  if (r.rfind("parse error", 0) == 0) {
    if (const auto p = r.find(": "); p != std::string::npos) r = r.substr(p + 2);
  }
  const auto q = r.find(" - ");
  if (q != std::string::npos) r = r.substr(q + 3);
  return r;
}

}  // namespace

Json parse(const std::string& text, const std::string& source) {
  try {
    return Json::parse(text, nullptr, /*allow_exceptions=*/true, /*ignore_comments=*/false);
  } catch (const Json::parse_error& e) {
    long line = 0, col = 0;
    lineColumn(text, e.byte > 0 ? e.byte - 1 : 0, line, col);
    throw InputError(source, line, col, "invalid JSON: " + reason(e.what()));
  } catch (const Json::exception& e) {
    // out_of_range 406: a number beyond double's range (found by fuzz_json);
    // nlohmann gives no position, only the number ("... parsing '1e400'"):
    // its first place in the text is where it stands.
    const std::string what = e.what();
    long line = 0, col = 0;
    const auto q1 = what.find('\''), q2 = what.rfind('\'');
    if (q1 != std::string::npos && q2 > q1 + 1) {
      const auto at = text.find(what.substr(q1 + 1, q2 - q1 - 1));
      if (at != std::string::npos) lineColumn(text, at, line, col);
    }
    throw InputError(source, line, col, "invalid JSON: " + reason(what));
  }
}

Json parseFile(const std::string& path) {
  std::ifstream in = openInputFile(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return parse(ss.str(), path);
}

namespace {
/// Whole numbers held as doubles become integers, so they are written
/// without a decimal point (docs/conventions.md: "100", not "100.0").
void integralNumbers(Json& v) {
  if (v.is_number_float()) {
    const double d = v.get<double>();
    if (std::isfinite(d) && d == std::floor(d) && std::abs(d) < 9007199254740992.0) {
      v = static_cast<std::int64_t>(d);
    }
  } else if (v.is_structured()) {
    for (auto& e : v) integralNumbers(e);
  }
}
}  // namespace

std::string dump(const Json& value, int indent) {
  Json v = value;
  integralNumbers(v);
  return v.dump(indent, ' ', /*ensure_ascii=*/false, Json::error_handler_t::replace);
}

Json quat(const Quat& q) {
  Json a = Json::array();
  for (double d : quatToWxyz(q)) a.push_back(d);
  return a;
}

namespace {
template <int N>
Eigen::Matrix<double, N, 1> numbers(const Json& v, const std::string& what) {
  if (!v.is_array() || v.size() != N) {
    throw InputError("", 0, 0, what + ": expected an array of " + std::to_string(N) + " numbers");
  }
  Eigen::Matrix<double, N, 1> out;
  for (int i = 0; i < N; ++i) {
    if (!v[i].is_number()) throw InputError("", 0, 0, what + ": element " + std::to_string(i) + " is not a number");
    out[i] = v[i].get<double>();
  }
  return out;
}
}  // namespace

Quat toQuat(const Json& value, const std::string& what) {
  const Eigen::Vector4d w = numbers<4>(value, what);
  return Quat(w[0], w[1], w[2], w[3]);
}

Vec3 toVec3(const Json& value, const std::string& what) { return numbers<3>(value, what); }

double numberOr(const Json& object, const std::string& key) {
  if (!object.is_object()) return std::numeric_limits<double>::quiet_NaN();
  const auto it = object.find(key);
  return it != object.end() && it->is_number() ? it->get<double>()
                                               : std::numeric_limits<double>::quiet_NaN();
}

}  // namespace jointkin::json
