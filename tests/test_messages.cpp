// The library speaks of quantities and its own setting names; only the
// front ends name their flags (issue 13).
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>

#include "test_util.hpp"

namespace jointkin {
namespace {

TEST(LibraryMessages, NoStringLiteralNamesACommandLineFlag) {
  namespace fs = std::filesystem;
  // A string literal holding "--word" (comments are not string literals).
  const std::regex flag(R"re("[^"\n]*--[a-z][a-z0-9-]+)re");
  int files = 0;
  for (const auto& e : fs::recursive_directory_iterator(test::sourcePath("src/jointkin"))) {
    const auto ext = e.path().extension();
    if (ext != ".cpp" && ext != ".hpp") continue;
    ++files;
    std::ifstream in(e.path());
    std::string line;
    for (int n = 1; std::getline(in, line); ++n) {
      const auto code = line.substr(0, line.find("//"));
      std::smatch m;
      EXPECT_FALSE(std::regex_search(code, m, flag)) << e.path().string() << ":" << n << ": " << line;
    }
  }
  EXPECT_GT(files, 40);
}

TEST(LibraryMessages, TheCliShowsItsFlags) {
  test::TempDir d;
  std::string s = "t,acc1_x,acc1_y,acc1_z,gyr1_x,gyr1_y,gyr1_z,acc2_x,acc2_y,acc2_z,gyr2_x,gyr2_y,gyr2_z\n";
  for (int k = 0; k < 200; ++k) s += std::to_string(k * 0.01) + ",0,0,9.81,60,0,0,0,0,9.81,0,0,0\n";
  test::writeText(d.file("deg.csv"), s);
  const auto r = test::runJointkin("info '" + d.file("deg.csv") + "'");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("rates in deg/s? (--gyr-unit deg/s)"), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("gyr_unit"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace jointkin
