// jointkin: a small JSON value type for reports, summaries and sidecars.
//
// Objects keep insertion order so reports read top-down as documented.
// Numbers are doubles written in their shortest round-trip form;
// non-finite numbers are written as null.
#pragma once

#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "jointkin/math/quaternion.hpp"

namespace jointkin::json {

class Value {
 public:
  enum class Type { Null, Bool, Number, String, Array, Object };

  Value() = default;
  Value(std::nullptr_t) {}
  Value(bool b) : type_(Type::Bool), bool_(b) {}
  Value(double d) : type_(Type::Number), number_(d) {}
  Value(int i) : Value(static_cast<double>(i)) {}
  Value(long i) : Value(static_cast<double>(i)) {}
  Value(long long i) : Value(static_cast<double>(i)) {}
  Value(unsigned i) : Value(static_cast<double>(i)) {}
  Value(unsigned long i) : Value(static_cast<double>(i)) {}
  Value(unsigned long long i) : Value(static_cast<double>(i)) {}
  Value(const char* s) : type_(Type::String), string_(s) {}
  Value(std::string s) : type_(Type::String), string_(std::move(s)) {}
  Value(const Vec3& v) : type_(Type::Array) {
    for (int i = 0; i < 3; ++i) array_.emplace_back(v[i]);
  }
  Value(const std::vector<double>& v) : type_(Type::Array) {
    for (double d : v) array_.emplace_back(d);
  }
  Value(const std::vector<std::string>& v) : type_(Type::Array) {
    for (const auto& s : v) array_.emplace_back(s);
  }

  static Value array() {
    Value v;
    v.type_ = Type::Array;
    return v;
  }
  static Value object() {
    Value v;
    v.type_ = Type::Object;
    return v;
  }
  /// A quaternion as [w, x, y, z].
  static Value quat(const Quat& q) {
    Value v = array();
    for (double d : quatToWxyz(q)) v.push(d);
    return v;
  }

  Type type() const { return type_; }
  bool isNull() const { return type_ == Type::Null; }
  bool isNumber() const { return type_ == Type::Number; }
  bool isString() const { return type_ == Type::String; }
  bool isArray() const { return type_ == Type::Array; }
  bool isObject() const { return type_ == Type::Object; }

  /// Object access: inserts when missing (turns null into an object).
  Value& operator[](const std::string& key);
  /// Object lookup; nullptr when missing or not an object.
  const Value* find(const std::string& key) const;
  bool contains(const std::string& key) const { return find(key) != nullptr; }
  /// Object lookup that throws Error naming the key when missing.
  const Value& at(const std::string& key) const;

  /// Copies every member of the object `other` into this object (same keys
  /// are overwritten); returns *this.
  Value& merge(const Value& other);

  /// Array append (turns null into an array).
  Value& push(Value v);
  const std::vector<Value>& items() const { return array_; }
  const std::vector<std::pair<std::string, Value>>& members() const { return object_; }
  std::size_t size() const { return isArray() ? array_.size() : object_.size(); }

  double asNumber() const;
  bool asBool() const;
  const std::string& asString() const;
  /// A 3-element numeric array as a vector.
  Vec3 asVec3() const;
  /// A 4-element [w,x,y,z] array as a quaternion.
  Quat asQuat() const;

  /// Serialises; indent < 0 writes one line.
  std::string dump(int indent = 2) const;

 private:
  void dumpTo(std::string& out, int indent, int depth) const;

  Type type_ = Type::Null;
  bool bool_ = false;
  double number_ = 0.0;
  std::string string_;
  std::vector<Value> array_;
  std::vector<std::pair<std::string, Value>> object_;
};

/// Parses JSON text; throws InputError naming `source`, line and column.
Value parse(const std::string& text, const std::string& source = "<json>");
/// Reads and parses a file; throws InputError when it cannot be read or parsed.
Value parseFile(const std::string& path);

}  // namespace jointkin::json
