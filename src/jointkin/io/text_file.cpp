#include "jointkin/io/text_file.hpp"

#include <charconv>
#include <fstream>

namespace jointkin {

std::string readFileLine(const std::string& path, long line_no) {
  std::ifstream in(path, std::ios::binary);
  std::string line;
  for (long i = 1; i <= line_no && std::getline(in, line); ++i) {
    if (i == line_no) {
      if (!line.empty() && line.back() == '\r') line.pop_back();
      return line;
    }
  }
  return {};
}

std::vector<std::string> splitFields(const std::string& line, char sep) {
  std::vector<std::string> out;
  std::size_t start = 0;
  for (;;) {
    const std::size_t end = line.find(sep, start);
    std::string f = line.substr(start, end == std::string::npos ? std::string::npos : end - start);
    const auto b = f.find_first_not_of(" \t\r");
    const auto e = f.find_last_not_of(" \t\r");
    out.push_back(b == std::string::npos ? std::string() : f.substr(b, e - b + 1));
    if (end == std::string::npos) break;
    start = end + 1;
  }
  return out;
}

void stripBom(std::string& s) {
  if (s.size() >= 3 && static_cast<unsigned char>(s[0]) == 0xEF &&
      static_cast<unsigned char>(s[1]) == 0xBB && static_cast<unsigned char>(s[2]) == 0xBF) {
    s.erase(0, 3);
  }
}

bool parseDouble(const char* begin, const char* end, double& out) {
  if (begin == end) return false;
  if (*begin == '+') ++begin;  // from_chars does not take a leading '+'
  const auto res = std::from_chars(begin, end, out);
  return res.ec == std::errc() && res.ptr == end;
}

}  // namespace jointkin
