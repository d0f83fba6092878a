#include "jointkin/io/output_file.hpp"

#include <unistd.h>

#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>

#include "jointkin/error.hpp"

namespace jointkin {

void writeFileAtomically(const std::string& path, const std::string& text) {
  if (path == "-") {
    std::fwrite(text.data(), 1, text.size(), stdout);
    std::fflush(stdout);
    return;
  }
  // Temporary name in the same directory so rename() is atomic.
  const std::string tmp = path + ".tmp." + std::to_string(::getpid());
  std::FILE* f = std::fopen(tmp.c_str(), "wb");
  if (!f) {
    throw InputError(path, 0, 0, std::string("cannot write output: ") + std::strerror(errno));
  }
  const bool ok = std::fwrite(text.data(), 1, text.size(), f) == text.size();
  const bool closed = std::fclose(f) == 0;
  if (!ok || !closed || std::rename(tmp.c_str(), path.c_str()) != 0) {
    const int err = errno;
    std::remove(tmp.c_str());
    throw InputError(path, 0, 0, std::string("cannot write output: ") + std::strerror(err));
  }
}

void appendNumber(std::string& out, double v, int digits) {
  if (std::isnan(v)) {
    out += "nan";
    return;
  }
  // Fast path: |v| in [1e-3, 1e6) printed with `digits` significant digits
  // by integer arithmetic (the common case for angles, quaternions, times
  // and IMU samples); the same text as to_chars' general format would give
  // up to trailing zeros, which are dropped. Everything else: to_chars.
  const double a = std::abs(v);
  if (a >= 1e-3 && a < 1e6 && digits >= 1 && digits <= 15) {
    static constexpr double kPow10[] = {1e0, 1e1, 1e2,  1e3,  1e4,  1e5,  1e6,  1e7,
                                        1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15};
    // Decimal exponent e: 10^e <= a < 10^(e+1), e in [-3, 5].
    int e = 5;
    while (e > -3 && a < (e >= 0 ? kPow10[e] : 1.0 / kPow10[-e])) --e;
    const int frac = digits - 1 - e;  // digits after the point
    if (frac >= 0 && frac <= 15) {
      const auto scaled = static_cast<std::uint64_t>(std::llround(a * kPow10[frac]));
      // Rounding may carry into a new digit (9.9999 -> 10.000): leave it to to_chars.
      if (scaled < static_cast<std::uint64_t>(kPow10[digits]) || frac == 0) {
        char buf[40];
        int n = 0;
        std::uint64_t ip = scaled, fp = 0;
        if (frac > 0) {
          const auto div = static_cast<std::uint64_t>(kPow10[frac]);
          ip = scaled / div;
          fp = scaled % div;
        }
        if (v < 0) buf[n++] = '-';
        char tmp[24];
        int m = 0;
        do {
          tmp[m++] = static_cast<char>('0' + ip % 10);
          ip /= 10;
        } while (ip);
        while (m) buf[n++] = tmp[--m];
        if (frac > 0 && fp > 0) {
          buf[n++] = '.';
          char f[16];
          for (int i = frac - 1; i >= 0; --i) {
            f[i] = static_cast<char>('0' + fp % 10);
            fp /= 10;
          }
          int last = frac;
          while (last > 0 && f[last - 1] == '0') --last;
          for (int i = 0; i < last; ++i) buf[n++] = f[i];
        }
        out.append(buf, static_cast<std::size_t>(n));
        return;
      }
    }
  }
  char buf[40];
  const auto res = std::to_chars(buf, buf + sizeof buf, v, std::chars_format::general, digits);
  out.append(buf, res.ptr);
}

}  // namespace jointkin
