// jointkin: per-sensor vendor exports (Xsens MT Manager text, Movella DOT CSV)
// and format detection. What each field means and its unit, with sources:
// docs/formats.md.
//
//   MT Manager text export: '//' metadata lines ("// Update Rate: 100.0Hz"),
//     then a tab-separated header (PacketCounter, SampleTimeFine, ..., Acc_X,
//     Acc_Y, Acc_Z, Gyr_X, Gyr_Y, Gyr_Z, ...). Acc in m/s^2, Gyr in rad/s.
//     SampleTimeFine counts 10 kHz ticks and wraps at 2^32 (MTi 1-/600-series)
//     or once a day, 864,000,000 ticks (MTi 10-/100-series); PacketCounter is
//     16-bit (wraps at 65536). Exports may leave SampleTimeFine empty: then
//     time = PacketCounter / update rate.
//   Movella DOT CSV export: metadata lines ("sep=,", "DeviceTag:,...",
//     "OutputRate:,60Hz", ...), then a comma-separated header. Acc in m/s^2,
//     Gyr in deg/s; SampleTimeFine in microseconds, PacketCounter and
//     SampleTimeFine wrap at 2^32. Recordings may start with rows whose
//     inertial values are all zero; those are skipped (with a warning).
#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>

#include "jointkin/error.hpp"
#include "jointkin/io/imu_csv.hpp"
#include "jointkin/io/text_file.hpp"

namespace jointkin {

namespace {

struct VendorSpec {
  ImuFormat format;
  char sep;
  double tick_s;                   // one SampleTimeFine tick [s]
  std::vector<double> time_wraps;  // moduli SampleTimeFine may wrap at
  double counter_wrap;             // PacketCounter modulus
  AccUnit acc;
  GyrUnit gyr;
  const char* rate_key;  // metadata key of the output rate
};

const VendorSpec kMtManager{ImuFormat::XsensMtManager,   '\t',         1e-4,
                            {864000000.0, 4294967296.0}, 65536.0,      AccUnit::MetersPerSecond2,
                            GyrUnit::RadPerSecond,       "Update Rate"};
const VendorSpec kDot{ImuFormat::MovellaDot, ',',          1e-6,
                      {4294967296.0},        4294967296.0, AccUnit::MetersPerSecond2,
                      GyrUnit::DegPerSecond, "OutputRate"};

const char* kInertial[] = {"Acc_X", "Acc_Y", "Acc_Z", "Gyr_X", "Gyr_Y", "Gyr_Z"};

bool hasField(const std::vector<std::string>& f, const char* name) {
  return std::find(f.begin(), f.end(), name) != f.end();
}

/// A vendor header: has Acc_X and a time or counter column.
bool isVendorHeader(const std::vector<std::string>& f) {
  return hasField(f, "Acc_X") &&
         (hasField(f, "PacketCounter") || hasField(f, "Counter") || hasField(f, "SampleTimeFine"));
}

/// The first number in `text` after `key` (e.g. "Update Rate: 100.0Hz" -> 100).
double numberAfter(const std::string& text, const std::string& key) {
  const auto k = text.find(key);
  if (k == std::string::npos) return 0.0;
  const auto p = text.find_first_of("0123456789", k + key.size());
  if (p == std::string::npos) return 0.0;
  auto e = p;
  while (e < text.size() && (std::isdigit(static_cast<unsigned char>(text[e])) || text[e] == '.')) {
    ++e;
  }
  double v = 0.0;
  return parseDouble(text.data() + p, text.data() + e, v) ? v : 0.0;
}

/// Undoes the wrap-around of a counter: a `raw` value below the previous one
/// is a wrap when some modulus of `moduli` makes the step positive and less
/// than half of it (the smallest such step is taken); anything else is the
/// counter going backwards, returned as NaN.
class Unwrapper {
 public:
  explicit Unwrapper(std::vector<double> moduli) : moduli_(std::move(moduli)) {}
  double next(double raw) {
    if (started_ && raw < prev_) {
      double best = std::numeric_limits<double>::infinity();
      for (double m : moduli_) {
        const double step = raw + m - prev_;
        if (step > 0.0 && step < 0.5 * m && step < best) best = step;
      }
      if (!std::isfinite(best)) return std::numeric_limits<double>::quiet_NaN();
      offset_ += best - (raw - prev_);
    }
    started_ = true;
    prev_ = raw;
    return raw + offset_;
  }

 private:
  std::vector<double> moduli_;
  double offset_ = 0.0, prev_ = 0.0;
  bool started_ = false;
};

/// The header line of a vendor export and the separator it uses, after the
/// metadata lines (which give the stated rate, into imu.header_rate_hz).
/// `line` ends at the header's line. Throws InputError for an export without
/// the raw signals or without a header.
std::vector<std::string> readVendorHeader(std::istream& in, const std::string& path,
                                          const VendorSpec& spec, long& line, char& sep,
                                          SingleImu& imu) {
  std::string text;
  std::vector<std::string> names;
  sep = spec.sep;
  while (readLineLimited(in, text, line + 1, path)) {
    ++line;
    if (line == 1) stripBom(text);
    if (!text.empty() && text.back() == '\r') text.pop_back();
    for (char c : {'\t', ',', ';'}) {
      const auto f = splitFields(text, c);
      if (f.size() > 1 && isVendorHeader(f)) {
        names = f;
        sep = c;
        break;
      }
      // A vendor header without the raw signals: an orientation-only export.
      if (f.size() > 1 && !hasField(f, "Acc_X") &&
          (hasField(f, "PacketCounter") || hasField(f, "SampleTimeFine")) &&
          (hasField(f, "Quat_W") || hasField(f, "Euler_X") || hasField(f, "FreeAcc_X") ||
           hasField(f, "dq_W"))) {
        throw InputError(path, line, 0,
                         "this export has no Acc_X ... Gyr_Z columns (orientation output of a "
                         "sensor-fusion mode); jointkin needs the raw signals: export or record "
                         "acceleration and angular velocity (DOT: a custom mode with Acc and "
                         "Gyr; MT Manager: Acceleration and Rate of Turn)");
      }
    }
    if (!names.empty()) break;
    if (text.find(spec.rate_key) != std::string::npos) {
      imu.header_rate_hz = numberAfter(text, spec.rate_key);
    }
  }
  if (names.empty()) {
    throw InputError(path, line, 0,
                     std::string("no ") + formatName(spec.format) +
                         " header line (with Acc_X and PacketCounter or SampleTimeFine) found");
  }
  return names;
}

/// The columns a vendor export's rows are read from (0-based; -1: absent).
struct VendorColumns {
  long inertial[6];            ///< Acc_X .. Gyr_Z
  long sample_time_fine = -1;  ///< SampleTimeFine
  long packet_counter = -1;    ///< PacketCounter (or the older "Counter")
};

VendorColumns vendorColumns(const std::vector<std::string>& names, const std::string& path,
                            const VendorSpec& spec, long header_line) {
  VendorColumns vc;
  for (int k = 0; k < 6; ++k) {
    const auto it = std::find(names.begin(), names.end(), kInertial[k]);
    if (it == names.end()) {
      throw InputError(path, header_line, 0,
                       std::string("missing column '") + kInertial[k] + "' in the " +
                           formatName(spec.format) +
                           " header: export the calibrated inertial data (Acc_X..Acc_Z, "
                           "Gyr_X..Gyr_Z); free acceleration and orientation are not enough");
    }
    vc.inertial[k] = it - names.begin();
  }
  const auto find = [&](const char* n) -> long {
    const auto it = std::find(names.begin(), names.end(), n);
    return it == names.end() ? -1 : static_cast<long>(it - names.begin());
  };
  // "Counter" is the older MT Manager name of the packet counter (MTw Awinda manual).
  vc.sample_time_fine = find("SampleTimeFine");
  vc.packet_counter = find("PacketCounter") >= 0 ? find("PacketCounter") : find("Counter");
  return vc;
}

SingleImu readVendor(std::istream& in, const std::string& path, const VendorSpec& spec,
                     const TrialReadOptions& opt) {
  SingleImu imu;
  imu.source = path;
  imu.format = spec.format;
  long line = 0;
  char sep = spec.sep;
  const std::vector<std::string> names = readVendorHeader(in, path, spec, line, sep, imu);
  const long header_line = line;
  const VendorColumns vc = vendorColumns(names, path, spec, header_line);
  const long* col = vc.inertial;
  const long c_stf = vc.sample_time_fine, c_pc = vc.packet_counter;
  std::string text;
  const double as = opt.acc_unit_given ? unitScale(opt.acc_unit) : unitScale(spec.acc);
  const double gs = opt.gyr_unit_given ? unitScale(opt.gyr_unit) : unitScale(spec.gyr);

  // Rows. Time from SampleTimeFine when the first row has it, else from
  // PacketCounter and the stated rate.
  std::vector<double> v;
  Unwrapper stf(spec.time_wraps), pc({spec.counter_wrap});
  bool use_stf = false, decided = false;
  std::size_t skipped_zero = 0;
  std::vector<std::string_view> f;
  auto number = [&](long c, const char* what, double& out) {
    const std::string_view s = f[static_cast<std::size_t>(c)];
    out = parseFiniteCell(s.data(), s.data() + s.size(), what, path, line, c + 1);
  };
  const long need = std::max({*std::max_element(col, col + 6), c_stf, c_pc});  // last column used
  while (readLineLimited(in, text, line + 1, path)) {
    ++line;
    if (!text.empty() && text.back() == '\r') text.pop_back();
    if (text.find_first_not_of(" \t,;") == std::string::npos) continue;  // blank
    splitFieldViews(text, sep, f);
    if (static_cast<long>(f.size()) <= need) {
      throw InputError(path, line, static_cast<long>(f.size()) + 1,
                       "truncated row: " + std::to_string(f.size()) + " fields, the header has " +
                           std::to_string(names.size()));
    }
    if (!decided) {
      use_stf = c_stf >= 0 && !f[static_cast<std::size_t>(c_stf)].empty();
      if (!use_stf && (c_pc < 0 || imu.header_rate_hz <= 0.0)) {
        throw InputError(path, line, c_stf >= 0 ? c_stf + 1 : 0,
                         "no time stamps: SampleTimeFine is empty or missing, and time from "
                         "PacketCounter needs the output rate in the metadata");
      }
      imu.time_source = use_stf ? "SampleTimeFine" : "PacketCounter";
      decided = true;
    }
    double r[6];
    for (int k = 0; k < 6; ++k) number(col[k], kInertial[k], r[k]);
    if (imu.t.empty() && std::all_of(r, r + 6, [](double x) { return x == 0.0; })) {
      ++skipped_zero;
      continue;
    }
    double count = 0.0, ticks = 0.0;
    const bool has_count = c_pc >= 0 && !f[static_cast<std::size_t>(c_pc)].empty();
    if (has_count) {
      number(c_pc, "PacketCounter", count);
      const double unwrapped = pc.next(count);
      if (std::isnan(unwrapped)) {
        throw InputError(
            path, line, c_pc + 1,
            "PacketCounter goes backwards: " + shortNumber(count) + " after a larger value");
      }
      imu.counter.push_back(static_cast<std::int64_t>(std::llround(unwrapped)));
    } else if (c_pc >= 0 && (!imu.counter.empty() || !use_stf)) {
      // A counter that stops, or the time source missing.
      throw InputError(path, line, c_pc + 1, "column 'PacketCounter': empty cell");
    }
    double t = 0.0;
    if (use_stf) {
      if (f[static_cast<std::size_t>(c_stf)].empty()) {
        throw InputError(path, line, c_stf + 1,
                         std::string("column 'SampleTimeFine': empty cell, though the first row has one") +
                             (imu.header_rate_hz > 0.0 ? ""
                                                       : " (time from PacketCounter would need the output "
                                                         "rate: the '// Update Rate: ...Hz' metadata "
                                                         "line is missing)"));
      }
      number(c_stf, "SampleTimeFine", ticks);
      t = stf.next(ticks) * spec.tick_s;
      if (std::isnan(t)) {
        throw InputError(path, line, c_stf + 1,
                         "time is not strictly increasing: SampleTimeFine " + shortNumber(ticks) +
                             " after a larger value (not a wrap-around)");
      }
    } else {
      t = static_cast<double>(imu.counter.back()) / imu.header_rate_hz;
    }
    if (!imu.t.empty() && !(t > imu.t.back())) {
      throw InputError(path, line, (use_stf ? c_stf : c_pc) + 1,
                       std::string("time is not strictly increasing (") + imu.time_source +
                           "): t = " + shortNumber(t) + " s after " + shortNumber(imu.t.back()) +
                           " s");
    }
    imu.t.push_back(t);
    imu.lines.push_back(line);
    for (int k = 0; k < 6; ++k) {
      v.push_back(sensorValue(r[k], k < 3 ? as : gs, k >= 3, kInertial[k], path, line, col[k] + 1));
    }
  }
  if (imu.counter.size() != imu.t.size()) imu.counter.clear();
  if (skipped_zero > 0) {
    imu.warnings.push_back(path + ": skipped " + std::to_string(skipped_zero) +
                           " leading rows whose inertial values are all zero");
  }
  finishImuRead(imu, v, opt.min_samples, line);
  if (imu.header_rate_hz > 0.0 && std::abs(imu.rate_hz / imu.header_rate_hz - 1.0) > 0.02) {
    imu.warnings.push_back(path + ": the time stamps give " + shortNumber(imu.rate_hz) +
                           " Hz, the metadata says " + shortNumber(imu.header_rate_hz) + " Hz");
  }
  return imu;
}

/// The format, from the first lines of the file.
ImuFormat detect(const std::string& path) {
  std::ifstream in = openInputFile(path);
  std::string text;
  for (int i = 0; i < 40 && readLineLimited(in, text, i + 1, path); ++i) {
    if (i == 0) {
      // UTF-16 (a vendor export saved as "Unicode"): its byte-order mark, or
      // a NUL beside every ASCII character. Said so, not "missing column".
      std::size_t nul = 0;
      for (char c : text) nul += c == '\0';
      const bool bom = text.size() >= 2 && ((text[0] == '\xFF' && text[1] == '\xFE') ||
                                            (text[0] == '\xFE' && text[1] == '\xFF'));
      if (bom || (text.size() >= 8 && 3 * nul >= text.size())) {
        throw InputError(path, 1, 0,
                         "the file looks UTF-16 encoded (an export saved as Unicode?): save it as "
                         "UTF-8 or ASCII");
      }
      stripBom(text);
    }
    if (!text.empty() && text.back() == '\r') text.pop_back();
    if (text.find_first_not_of(" \t") == std::string::npos) continue;
    if (text.rfind("//", 0) == 0) return ImuFormat::XsensMtManager;
    if (text.rfind("sep=", 0) == 0 || text.rfind("DeviceTag", 0) == 0) {
      return ImuFormat::MovellaDot;
    }
    // A vendor header: the counter or the fine time stamp (with or without
    // the raw signals; the reader says what is missing).
    auto vendor = [](const std::vector<std::string>& f) {
      return isVendorHeader(f) || hasField(f, "PacketCounter") || hasField(f, "SampleTimeFine");
    };
    if (vendor(splitFields(text, '\t'))) return ImuFormat::XsensMtManager;
    if (vendor(splitFields(text, ','))) return ImuFormat::MovellaDot;
    if (text[0] != '#') return ImuFormat::Generic;  // a generic header (or not ours)
  }
  return ImuFormat::Generic;
}

}  // namespace

const char* formatName(ImuFormat f) {
  switch (f) {
    case ImuFormat::XsensMtManager:
      return "Xsens MT Manager export";
    case ImuFormat::MovellaDot:
      return "Movella DOT export";
    default:
      return "per-sensor CSV";
  }
}

SingleImu readImuFile(const std::string& path, const TrialReadOptions& options) {
  const ImuFormat f = detect(path);
  if (f == ImuFormat::Generic) return readImuCsv(path, options);
  std::ifstream in = openInputFile(path);
  return readVendor(in, path, f == ImuFormat::XsensMtManager ? kMtManager : kDot, options);
}

}  // namespace jointkin
