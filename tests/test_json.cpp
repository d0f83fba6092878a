#include <cmath>

#include "jointkin/error.hpp"
#include "jointkin/io/json_file.hpp"
#include "test_util.hpp"

namespace jointkin {
namespace {

TEST(Json, DumpParseRoundTrip) {
  Json v = Json::object();
  v["name"] = "a \"quoted\"\nline";
  v["n"] = 42;
  v["x"] = 0.1234567890123;
  v["r1"] = Vec3(0.1, -0.2, 0.3);
  v["ok"] = true;
  v["none"] = nullptr;
  v["list"].push_back(Json::object());
  v["list"][0]["k"] = 1.5;
  v["q"] = json::quat(Quat(0.5, 0.5, -0.5, 0.5));
  const Json back = json::parse(json::dump(v));
  EXPECT_EQ(back.at("name").get<std::string>(), "a \"quoted\"\nline");
  EXPECT_EQ(back.at("n").get<double>(), 42);
  EXPECT_EQ(back.at("x").get<double>(), 0.1234567890123);  // shortest round trip
  EXPECT_EQ(back.at("r1").get<Vec3>(), Vec3(0.1, -0.2, 0.3));
  EXPECT_TRUE(back.at("ok").get<bool>());
  EXPECT_TRUE(back.at("none").is_null());
  EXPECT_EQ(back.at("list")[0].at("k").get<double>(), 1.5);
  EXPECT_EQ(json::toQuat(back.at("q")).coeffs(), Quat(0.5, 0.5, -0.5, 0.5).coeffs());
  // Insertion order is kept.
  EXPECT_EQ(back.begin().key(), "name");
}

TEST(Json, UpdateCopiesMembersInOrderAndOverwrites) {
  Json a = Json::object(), b = Json::object();
  a["x"] = 1;
  a["y"] = 2;
  b["y"] = 3;
  b["z"] = 4;
  a.update(b);
  EXPECT_EQ(json::dump(a, -1), "{\"x\":1,\"y\":3,\"z\":4}");
}

TEST(Json, NonFiniteIsNullAndBadUtf8IsReplaced) {
  Json v = Json::object();
  v["bad"] = std::nan("");
  v["inf"] = -HUGE_VAL;
  EXPECT_EQ(json::dump(v, -1), "{\"bad\":null,\"inf\":null}");
  Json s = std::string("caf\xe9.csv");  // Latin-1 file name
  EXPECT_EQ(json::dump(s, -1), "\"caf\xef\xbf\xbd.csv\"");
}

TEST(Json, ParseErrorNamesLineAndColumn) {
  try {
    json::parse("{\n  \"a\": 1,\n  \"b\" 2\n}", "x.json");
    FAIL() << "no exception";
  } catch (const InputError& e) {
    EXPECT_EQ(e.file(), "x.json");
    EXPECT_EQ(e.line(), 3);
    EXPECT_EQ(e.column(), 7);  // the '2'
    EXPECT_NE(e.message().find("invalid JSON"), std::string::npos) << e.what();
  }
}

// Strict numbers and strings: the hand-written parser this replaces accepted
// nan, +1 and 0x10, and ended a bad \u escape in std::terminate (fuzz_json).
TEST(Json, StrictNumbersAndStrings) {
  EXPECT_EQ(json::parse("\"a\\u00e9\\ud83d\\ude00\\/\"").get<std::string>(),
            "a\xc3\xa9\xf0\x9f\x98\x80/");
  for (const char* bad : {"nan", "NaN", "+1", "0x10", "01", "1.", "[1,]", "{\"a\":1,}",
                          "// c\n1", "2E444", "[-1e999]", "\"\\u00zz\"", "\"\\u12\"", "\"\\ud83d\"", "\"\\udc00\"",
                          "\"\\ud83d\\u0041\"", "\"\\q\"", "\"a\tb\"", "", "1 2"}) {
    EXPECT_THROW(json::parse(bad), InputError) << bad;
  }
}

TEST(Json, VectorsAreCheckedOnTheWayIn) {
  EXPECT_EQ(json::parse("[1, 2.5, -3]").get<Vec3>(), Vec3(1, 2.5, -3));
  EXPECT_THROW(json::parse("[1, 2]").get<Vec3>(), InputError);
  EXPECT_THROW(json::parse("[1, \"2\", 3]").get<Vec3>(), InputError);
  EXPECT_THROW(json::toQuat(json::parse("[1, 0, 0]")), InputError);
  EXPECT_TRUE(std::isnan(json::numberOr(json::parse("{\"a\": \"x\"}"), "a")));
  EXPECT_EQ(json::numberOr(json::parse("{\"a\": 2}"), "a"), 2.0);
}

TEST(Json, ParseFileNamesTheFile) {
  test::TempDir d;
  EXPECT_THROW(json::parseFile(d.file("missing.json")), InputError);
  test::writeText(d.file("bad.json"), "{\"a\": nan}");
  try {
    json::parseFile(d.file("bad.json"));
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(e.file(), d.file("bad.json"));
    EXPECT_EQ(e.line(), 1);
  }
}

}  // namespace
}  // namespace jointkin
