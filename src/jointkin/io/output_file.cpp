#include "jointkin/io/output_file.hpp"

#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "jointkin/error.hpp"

namespace jointkin {

namespace {

// Temporary files being written, for removal on SIGINT/SIGTERM/SIGHUP. Fixed
// slots of plain memory: the handler may only use async-signal-safe calls.
constexpr int kTempSlots = 64;
constexpr std::size_t kTempPathMax = 4096;
constexpr std::size_t kNameMax = 255;  // a file name's bytes (NAME_MAX on Linux)
struct TempSlot {
  std::atomic<int> used{0};
  char path[kTempPathMax];
};
TempSlot g_temp[kTempSlots];

extern "C" void removeTempFilesAndRaise(int sig) {
  for (auto& slot : g_temp) {
    if (slot.used.load() == 2) ::unlink(slot.path);
  }
  ::signal(sig, SIG_DFL);
  ::raise(sig);
}

/// Registers a temporary path (-1 when it does not fit a slot: then it is
/// simply not cleaned up on a signal).
int registerTemp(const std::string& path) {
  if (path.size() >= kTempPathMax) return -1;
  for (int i = 0; i < kTempSlots; ++i) {
    int expected = 0;
    if (g_temp[i].used.compare_exchange_strong(expected, 1)) {
      std::memcpy(g_temp[i].path, path.c_str(), path.size() + 1);
      g_temp[i].used.store(2);
      return i;
    }
  }
  return -1;
}

void releaseTemp(int slot) {
  if (slot >= 0) g_temp[slot].used.store(0);
}

[[noreturn]] void writeError(const std::string& path, int err) {
  throw InputError(path, 0, 0, std::string("cannot write output: ") + std::strerror(err));
}

/// Writes all of text to an open stream and flushes it; false on any error.
/// In pieces of 8 MiB: a write(2) to a file is not interrupted, so a signal
/// (and the removal of the temporary file) waits for at most one piece.
bool writeAll(std::FILE* f, const std::string& text) {
  constexpr std::size_t kPiece = std::size_t{8} << 20;
  for (std::size_t at = 0; at < text.size(); at += kPiece) {
    const std::size_t n = std::min(kPiece, text.size() - at);
    if (std::fwrite(text.data() + at, 1, n, f) != n || std::fflush(f) != 0) return false;
  }
  return std::fflush(f) == 0;
}

}  // namespace

void removeTempFilesOnSignals() {
  for (int sig : {SIGINT, SIGTERM, SIGHUP}) {
    struct sigaction old {};
    if (::sigaction(sig, nullptr, &old) == 0 && old.sa_handler == SIG_IGN) continue;  // nohup
    struct sigaction sa {};
    sa.sa_handler = removeTempFilesAndRaise;
    sigemptyset(&sa.sa_mask);
    ::sigaction(sig, &sa, nullptr);
  }
}

namespace {

/// Where a write of `path` lands: "-" (stdout), a device / FIFO / socket
/// (written directly), or a regular file (through a temporary beside it).
struct Target {
  std::string path;     ///< as given (for messages)
  std::string file;     ///< the file written: a symlink resolved
  bool direct = false;  ///< stdout or a non-regular file
};

Target resolveTarget(const std::string& path) {
  Target t{path, path, path == "-"};
  if (t.direct) return t;
  namespace fs = std::filesystem;
  std::error_code ec;
  // A symlink is written through: the file it points to is replaced.
  fs::path target = path;
  if (fs::is_symlink(fs::symlink_status(target, ec))) {
    target = fs::weakly_canonical(target, ec);
    if (ec) writeError(path, ec.value());
  }
  t.file = target.string();
  // Devices, FIFOs and sockets are written directly (they cannot be renamed onto).
  const fs::file_status st = fs::status(target, ec);
  if (!ec && fs::exists(st) && !fs::is_regular_file(st)) {
    if (fs::is_directory(st)) writeError(path, EISDIR);
    t.direct = true;
  }
  return t;
}

void writeDirect(const Target& t, const std::string& text) {
  if (t.path == "-") {
    errno = 0;
    if (!writeAll(stdout, text)) writeError("<stdout>", errno ? errno : EIO);
    return;
  }
  std::FILE* f = std::fopen(t.file.c_str(), "wb");
  if (!f) writeError(t.path, errno);
  errno = 0;
  const bool ok = writeAll(f, text);
  const int err = errno;
  if (std::fclose(f) != 0 || !ok) writeError(t.path, err ? err : EIO);
}

std::atomic<unsigned> g_temp_counter{0};

/// A temporary name in the target's folder (rename() is atomic there):
/// NAME.tmp.PID, or .jointkin.PID.N.tmp where that would pass NAME_MAX.
std::string temporaryName(const std::string& file) {
  namespace fs = std::filesystem;
  const fs::path p = file;
  const std::string suffix = ".tmp." + std::to_string(::getpid()) + "." +
                             std::to_string(g_temp_counter.fetch_add(1));
  if (p.filename().string().size() + suffix.size() <= kNameMax) return file + suffix;
  return (p.parent_path() / (".jointkin" + suffix)).string();
}

/// Writes text to a temporary file beside t.file; its name (registered for
/// removal on signals, slot in *slot). Throws InputError; nothing is left.
std::string writeTemporary(const Target& t, const std::string& text, int* slot) {
  const std::string tmp = temporaryName(t.file);
  *slot = registerTemp(tmp);
  std::FILE* f = std::fopen(tmp.c_str(), "wb");
  if (!f) {
    const int err = errno;
    releaseTemp(*slot);
    writeError(t.path, err);
  }
  errno = 0;
  const bool ok = writeAll(f, text);
  int err = errno;
  const bool closed = std::fclose(f) == 0;
  if (!closed && !err) err = errno;
  if (!ok || !closed) {
    std::remove(tmp.c_str());
    releaseTemp(*slot);
    writeError(t.path, err ? err : EIO);
  }
  return tmp;
}

/// The thread's open transaction (the outermost), or null.
thread_local OutputTransaction* t_transaction = nullptr;

}  // namespace

struct OutputTransaction::Staged {
  Target target;
  std::string text;  ///< direct targets: written at commit
  std::string tmp;   ///< regular files: the temporary written now
  int slot = -1;
};

OutputTransaction::OutputTransaction() {
  if (!t_transaction) {
    t_transaction = this;
    owner_ = true;
  }
}

OutputTransaction::~OutputTransaction() {
  if (!owner_) return;
  discard();
  t_transaction = nullptr;
}

void OutputTransaction::discard() {
  for (Staged& s : staged_) {
    if (!s.tmp.empty()) {
      std::remove(s.tmp.c_str());
      releaseTemp(s.slot);
    }
  }
  staged_.clear();
}

bool OutputTransaction::active() { return t_transaction != nullptr; }

std::string OutputTransaction::readablePath(const std::string& path) {
  if (t_transaction) {
    for (const Staged& s : t_transaction->staged_) {
      if (s.target.path == path && !s.tmp.empty()) return s.tmp;
    }
  }
  return path;
}

void OutputTransaction::stage(const std::string& path, const std::string& text) {
  Target t = resolveTarget(path);
  for (Staged& s : staged_) {
    if (s.target.file == t.file && t.file != "-") {
      // One run writing one file twice is a bug of the run's plan; keep the last.
      if (!s.tmp.empty()) {
        std::remove(s.tmp.c_str());
        releaseTemp(s.slot);
        s.tmp = writeTemporary(t, text, &s.slot);
      } else {
        s.text = text;
      }
      return;
    }
  }
  Staged s;
  s.target = std::move(t);
  if (s.target.direct) {
    s.text = text;
  } else {
    s.tmp = writeTemporary(s.target, text, &s.slot);
  }
  staged_.push_back(std::move(s));
}

void OutputTransaction::commit() {
  if (!owner_) return;
  // Standard output and devices first: when one of them fails (a full
  // device, a closed pipe), no file has been replaced yet.
  for (Staged& s : staged_) {
    if (s.target.direct) writeDirect(s.target, s.text);
  }
  for (Staged& s : staged_) {
    if (s.tmp.empty()) continue;
    if (std::rename(s.tmp.c_str(), s.target.file.c_str()) != 0) {
      const int err = errno;
      discard();
      writeError(s.target.path, err);
    }
    releaseTemp(s.slot);
    s.tmp.clear();
  }
  staged_.clear();
}

void writeFileAtomically(const std::string& path, const std::string& text) {
  if (t_transaction) {
    t_transaction->stage(path, text);
    return;
  }
  const Target t = resolveTarget(path);
  if (t.direct) {
    writeDirect(t, text);
    return;
  }
  int slot = -1;
  const std::string tmp = writeTemporary(t, text, &slot);
  if (std::rename(tmp.c_str(), t.file.c_str()) != 0) {
    const int err = errno;
    std::remove(tmp.c_str());
    releaseTemp(slot);
    writeError(path, err);
  }
  releaseTemp(slot);
}

void appendNumber(std::string& out, double v, int digits) {
  if (std::isnan(v)) {
    out += "nan";
    return;
  }
  // Fast path: |v| in [1e-3, 1e6) printed with `digits` significant digits
  // by integer arithmetic (the common case for angles, quaternions, times
  // and IMU samples); everything else: to_chars. Not byte-identical to
  // to_chars' general format: a * 10^k is rounded in binary, so a value
  // within an ulp of a decimal tie may round the other way in the last digit
  // (measured: 2 of 4 million angles-CSV numbers differ, by one unit in the
  // 10th digit). Worth it: BM_FormatNumber 33 M numbers/s against
  // BM_FormatNumberToChars 16 M/s (docs/performance.md).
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
