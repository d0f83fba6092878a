// jointkin: JSON documents (reports, summaries, simulator sidecars) on
// nlohmann-json.
//
// `Json` keeps the keys in insertion order, so reports read top-down as
// docs/conventions.md lists them. Reading is strict RFC 8259 (no NaN, no hex,
// no leading '+', no comments); errors name the source, line and column.
// Writing turns non-finite numbers into null and replaces invalid UTF-8 (a
// file name in another encoding) instead of failing.
#pragma once

#include <string>

#include <nlohmann/json.hpp>

#include "jointkin/math/quaternion.hpp"

namespace jointkin {

using Json = nlohmann::ordered_json;

namespace json {

/// Parses JSON text; throws InputError naming `source`, line and column.
Json parse(const std::string& text, const std::string& source = "<json>");
/// Reads and parses a file; throws InputError when it cannot be read or parsed.
Json parseFile(const std::string& path);
/// Serialises (indent < 0: one line).
std::string dump(const Json& value, int indent = 2);

/// A quaternion as [w, x, y, z].
Json quat(const Quat& q);
/// A [w, x, y, z] array as a quaternion; throws InputError naming `what`.
Quat toQuat(const Json& value, const std::string& what = "quaternion");
/// A numeric 3-array as a vector; throws InputError naming `what`.
Vec3 toVec3(const Json& value, const std::string& what = "3-vector");
/// The number under `key` of an object, NaN when it is missing or not a number.
double numberOr(const Json& object, const std::string& key);

}  // namespace json
}  // namespace jointkin

namespace nlohmann {
/// Vec3 <-> [x, y, z], so `report["r1"] = r1` and `j.get<Vec3>()` work.
template <>
struct adl_serializer<jointkin::Vec3> {
  template <class J>
  static void to_json(J& j, const jointkin::Vec3& v) {
    j = J::array({v.x(), v.y(), v.z()});
  }
  template <class J>
  static void from_json(const J& j, jointkin::Vec3& v) {
    v = jointkin::json::toVec3(j);
  }
};
}  // namespace nlohmann
