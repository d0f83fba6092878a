#include "jointkin/error.hpp"
#include "jointkin/io/json.hpp"
#include "test_util.hpp"

namespace jointkin {
namespace {

TEST(Json, DumpParseRoundTrip) {
  json::Value v = json::Value::object();
  v["name"] = "a \"quoted\"\nline";
  v["n"] = 42;
  v["x"] = 0.1234567890123;
  v["r1"] = Vec3(0.1, -0.2, 0.3);
  v["ok"] = true;
  v["none"] = nullptr;
  v["list"].push(json::Value::object())["k"] = 1.5;
  const json::Value back = json::parse(v.dump());
  EXPECT_EQ(back.at("name").asString(), "a \"quoted\"\nline");
  EXPECT_EQ(back.at("n").asNumber(), 42);
  EXPECT_DOUBLE_EQ(back.at("x").asNumber(), 0.1234567890123);
  EXPECT_EQ(back.at("r1").asVec3(), Vec3(0.1, -0.2, 0.3));
  EXPECT_TRUE(back.at("ok").asBool());
  EXPECT_TRUE(back.at("none").isNull());
  EXPECT_EQ(back.at("list").items()[0].at("k").asNumber(), 1.5);
  // Insertion order is kept.
  EXPECT_EQ(back.members().front().first, "name");
}

TEST(Json, NonFiniteIsNull) {
  json::Value v = json::Value::object();
  v["bad"] = std::nan("");
  EXPECT_EQ(v.dump(-1), "{\"bad\":null}");
}

TEST(Json, ParseErrorNamesLineAndColumn) {
  try {
    json::parse("{\n  \"a\": 1,\n  \"b\" 2\n}", "x.json");
    FAIL() << "no exception";
  } catch (const InputError& e) {
    EXPECT_EQ(e.file(), "x.json");
    EXPECT_EQ(e.line(), 3);
    EXPECT_GT(e.column(), 1);
  }
}

}  // namespace
}  // namespace jointkin
