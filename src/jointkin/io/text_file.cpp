#include "jointkin/io/text_file.hpp"

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cstring>
#include <filesystem>
#include <cmath>
#include <cstdio>
#include <fstream>

#include "jointkin/error.hpp"

namespace jointkin {

std::ifstream openInputFile(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) {
    throw InputError(path, 0, 0, "is a folder, not a file");
  }
  errno = 0;
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    throw InputError(path, 0, 0, std::string("cannot open file: ") +
                                     std::strerror(errno ? errno : ENOENT));
  }
  return in;
}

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

bool readLineLimited(std::istream& in, std::string& text, long line, const std::string& name) {
  text.clear();
  std::streambuf* sb = in.rdbuf();
  for (;;) {
    const int c = sb->sbumpc();
    if (c == std::char_traits<char>::eof()) {
      in.setstate(std::ios::eofbit);
      if (text.empty()) in.setstate(std::ios::failbit);
      return !text.empty();
    }
    if (c == '\n') return true;
    if (text.size() >= kMaxLineBytes) {
      throw InputError(name, line, 0,
                       "line longer than 1 MiB: not a text table (a binary file, data without "
                       "line breaks, or line breaks that are bare carriage returns?)");
    }
    text.push_back(static_cast<char>(c));
  }
}

bool nextContentLine(std::istream& in, std::string& text, long& line, const std::string& name) {
  while (readLineLimited(in, text, line + 1, name)) {
    ++line;
    if (line == 1) stripBom(text);
    const auto b = text.find_first_not_of(" \t\r");
    if (b == std::string::npos || text[b] == '#') continue;
    return true;
  }
  return false;
}

std::vector<std::string> readHeaderFields(std::istream& in, long& line, const std::string& name) {
  std::string text;
  if (!nextContentLine(in, text, line, name)) return {};
  return splitFields(text);
}

std::vector<std::string> splitFields(const std::string& line, char sep) {
  std::vector<std::string_view> views;
  splitFieldViews(line, sep, views);
  return {views.begin(), views.end()};
}

void splitFieldViews(std::string_view line, char sep, std::vector<std::string_view>& out) {
  out.clear();
  std::size_t start = 0;
  for (;;) {
    const std::size_t end = line.find(sep, start);
    std::string_view f =
        line.substr(start, end == std::string_view::npos ? line.npos : end - start);
    const auto b = f.find_first_not_of(" \t\r");
    const auto e = f.find_last_not_of(" \t\r");
    out.push_back(b == std::string_view::npos ? std::string_view() : f.substr(b, e - b + 1));
    if (end == std::string_view::npos) break;
    start = end + 1;
  }
}

std::string shortNumber(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

void stripBom(std::string& s) {
  if (s.size() >= 3 && static_cast<unsigned char>(s[0]) == 0xEF &&
      static_cast<unsigned char>(s[1]) == 0xBB && static_cast<unsigned char>(s[2]) == 0xBF) {
    s.erase(0, 3);
  }
}

bool parseDouble(const char* begin, const char* end, double& out) {
  if (begin == end) return false;
  if (*begin == '+') {  // from_chars does not take a leading '+'
    if (++begin == end || *begin == '-') return false;
  }
  const auto res = std::from_chars(begin, end, out);
  return res.ec == std::errc() && res.ptr == end;
}

double parseFiniteCell(const char* b, const char* e, const std::string& name,
                       const std::string& path, long line, long column) {
  double v;
  if (!parseDouble(b, e, v)) {
    if (b != e) {
      // A number beyond double's range (1e400) is not "not a number".
      const char* q = *b == '+' ? b + 1 : b;
      double dummy;
      const auto res = std::from_chars(q, e, dummy);
      if (res.ec == std::errc::result_out_of_range && res.ptr == e) {
        throw InputError(path, line, column,
                         "column '" + name + "': number out of range: '" +
                             std::string(b, std::min<std::size_t>(e - b, 40)) + "'");
      }
    }
    const std::string cell(b, std::min<std::size_t>(static_cast<std::size_t>(e - b), 40));
    throw InputError(path, line, column,
                     b == e ? "column '" + name + "': empty cell"
                            : "column '" + name + "': not a number: '" + cell +
                                  (e - b > 40 ? "...'" : "'"));
  }
  if (!std::isfinite(v)) {
    throw InputError(path, line, column,
                     "column '" + name + "': non-finite value '" + std::string(b, e) +
                         "' (NaN/inf are not allowed)");
  }
  return v;
}

double sensorValue(double value, double scale, bool gyro, const std::string& name,
                   const std::string& path, long line, long column) {
  const double v = value * scale;
  const double limit = gyro ? kMaxRate : kMaxSpecificForce;
  if (!(std::abs(v) <= limit)) {
    // Rates in deg/s read as rad/s are the common mistake: say so.
    const bool deg = gyro && scale == 1.0 && std::abs(value) <= kMaxRate * 180.0 / M_PI;
    throw InputError(path, line, column,
                     "column '" + name + "': " + shortNumber(value) +
                         (gyro ? " is beyond any gyroscope's range (|rate| <= 50 rad/s = 2865 deg/s)"
                               : " is beyond any accelerometer's range (|specific force| <= 50 g)") +
                         (deg ? "; rates in deg/s? (gyr_unit deg/s)"
                              : "; a sentinel, a corrupt row or the wrong unit (acc_unit / "
                                "gyr_unit)?"),
                     deg ? Setting::GyrUnit : Setting::None, deg ? "deg/s" : "");
  }
  return v;
}

std::vector<std::size_t> requiredColumns(const std::vector<std::string>& names,
                                         const std::vector<const char*>& need,
                                         const std::string& path, long line) {
  std::vector<std::size_t> idx;
  idx.reserve(need.size());
  for (const char* c : need) {
    const auto it = std::find(names.begin(), names.end(), c);
    if (it == names.end()) {
      throw InputError(path, line, 0, std::string("missing column '") + c + "' in the header");
    }
    idx.push_back(static_cast<std::size_t>(it - names.begin()));
  }
  return idx;
}

}  // namespace jointkin
