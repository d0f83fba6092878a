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

TEST(Json, MergeCopiesMembersInOrderAndOverwrites) {
  json::Value a = json::Value::object(), b = json::Value::object();
  a["x"] = 1;
  a["y"] = 2;
  b["y"] = 3;
  b["z"] = 4;
  a.merge(b);
  EXPECT_EQ(a.dump(-1), "{\"x\":1,\"y\":3,\"z\":4}");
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

// Strict strings (found by fuzz_json: a bad \u escape ended in std::terminate).
TEST(Json, StringEscapesAreStrict) {
  EXPECT_EQ(json::parse("\"a\\u00e9\\ud83d\\ude00\\/\"").asString(),
            "a\xc3\xa9\xf0\x9f\x98\x80/");
  for (const char* bad : {"\"\\u00zz\"", "\"\\u12\"", "\"\\ud83d\"", "\"\\udc00\"",
                          "\"\\ud83d\\u0041\"", "\"\\q\"", "\"a\tb\""}) {
    EXPECT_THROW(json::parse(bad), InputError) << bad;
  }
}

}  // namespace
}  // namespace jointkin

#include <random>

#include "jointkin/io/output_file.hpp"
#include "jointkin/io/text_file.hpp"

namespace jointkin {
namespace {

// The fast formatter keeps `digits` significant digits: reading the text
// back gives the value to within half a unit in the last digit.
TEST(AppendNumber, SignificantDigitsAndRoundTrip) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> U(-7.0, 6.0), S(-1.0, 1.0);
  for (int i = 0; i < 20000; ++i) {
    const double v = std::copysign(std::pow(10.0, U(rng)), S(rng));
    for (int digits : {6, 10, 12}) {
      std::string s;
      appendNumber(s, v, digits);
      double back = 0;
      ASSERT_TRUE(parseDouble(s.data(), s.data() + s.size(), back)) << s;
      EXPECT_LE(std::abs(back - v), 0.5000001 * std::abs(v) * std::pow(10.0, 1 - digits)) << s;
    }
  }
  std::string s;
  appendNumber(s, 9.99999999999, 10);
  EXPECT_EQ(s, "10");
  s.clear();
  appendNumber(s, -0.25, 10);
  EXPECT_EQ(s, "-0.25");
  s.clear();
  appendNumber(s, 12.0, 12);
  EXPECT_EQ(s, "12");
}

}  // namespace
}  // namespace jointkin
