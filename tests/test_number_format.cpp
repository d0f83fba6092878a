#include <random>

#include "jointkin/io/output_file.hpp"
#include "jointkin/io/text_file.hpp"
#include "test_util.hpp"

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
