#include "jointkin/io/trial_csv.hpp"

#include <libfccp/csv.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "jointkin/error.hpp"
#include "jointkin/io/chain_csv.hpp"
#include "jointkin/io/output_file.hpp"
#include "jointkin/io/text_file.hpp"
#include "jointkin/io/trial_stream.hpp"
#include "jointkin/math/quaternion.hpp"

namespace jointkin {

namespace {

/// Comment lines as nextContentLine has them: blank, or '#' after spaces and tabs
/// (fast-cpp-csv-parser's own policy takes '#' in the first column only).
struct IndentedHashComment {
  static bool is_comment(const char* line) {
    while (*line == ' ' || *line == '\t' || *line == '\r') ++line;
    return *line == '#' || *line == '\0';
  }
};

using TrialReader = io::CSVReader<kTrialColumns, io::trim_chars<' ', '\t'>, io::no_quote_escape<','>,
                                  io::throw_on_overflow, IndentedHashComment>;

/// The header as the file has it: the first line that is not a comment or blank.
struct HeaderScan {
  long line = 0;
  std::vector<std::string> names;
};

HeaderScan scanHeader(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  HeaderScan h;
  long n = 0;
  h.names = readHeaderFields(in, n, path);
  if (!h.names.empty()) h.line = n;
  return h;
}

}  // namespace

const std::vector<std::string>& trialColumns() {
  static const std::vector<std::string> cols = {"t",      "acc1_x", "acc1_y", "acc1_z", "gyr1_x",
                                                "gyr1_y", "gyr1_z", "acc2_x", "acc2_y", "acc2_z",
                                                "gyr2_x", "gyr2_y", "gyr2_z"};
  return cols;
}

namespace {

/// Why a header line that lacks a column may not be what it seems: the usual
/// export accidents, as a hint for the message ("" when none applies).
std::string headerHint(const std::vector<std::string>& names) {
  std::string all;
  for (const auto& n : names) all += n + ",";
  auto has = [&](const char* what) { return all.find(what) != std::string::npos; };
  if (has("\xFF\xFE") || has("\xFE\xFF")) {
    return " (the file looks UTF-16 encoded: save it as UTF-8 or ASCII)";
  }
  if (const auto nuls = std::count(all.begin(), all.end(), '\0'); nuls > 0) {
    // UTF-16 text: a NUL beside every ASCII character; anything else with NULs is binary.
    std::size_t alternate = 0;
    for (std::size_t i = 1; i < all.size(); i += 2) alternate += (all[i] == '\0') != (all[i - 1] == '\0');
    return 4 * alternate >= all.size() ? " (the file looks UTF-16 encoded: save it as UTF-8 or ASCII)"
                                       : " (the file holds NUL bytes: a binary file, not a CSV)";
  }
  if (all.find('\r') != std::string::npos) {
    return " (the lines end in a bare carriage return: convert the line breaks to LF or CRLF)";
  }
  if (names.size() == 1 && has(";")) return " (fields separated by ';': jointkin reads ',')";
  if (names.size() == 1 && has("\t")) return " (fields separated by tabs: jointkin reads ',')";
  if (has("\"")) return " (quoted column names: write them without quotes)";
  std::string lower = all;
  for (char& c : lower) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (lower != all && lower.find("acc1_x") != std::string::npos) {
    return " (column names are case-sensitive: t, acc1_x, ... in lower case)";
  }
  if (const auto chain = chainSensorNames(names); chain.size() >= 2) {
    return " (a chain trial of " + std::to_string(chain.size()) +
           " sensors: smooth, filter and batch read it as one chain, Python smooth_chain and "
           "filter_chain, docs/chain.md)";
  }
  if (has("Acc_X") || has("PacketCounter") || has("SampleTimeFine") || has("Quat_")) {
    return " (a vendor export: give the sensors' files one per sensor (imu1,imu2), docs/formats.md)";
  }
  return "";
}

}  // namespace

std::vector<long> mapTrialHeader(const std::vector<std::string>& names, const std::string& path,
                                 long line) {
  const auto& cols = trialColumns();
  std::vector<long> file_col(kTrialColumns, 0);
  for (int k = 0; k < kTrialColumns; ++k) {
    const auto it = std::find(names.begin(), names.end(), cols[k]);
    if (it == names.end()) {
      // A header that is all numbers is data without a header.
      double d;
      const std::string& first = names.front();
      if (parseDouble(first.data(), first.data() + first.size(), d)) {
        throw InputError(path, line, 1,
                         "no header: the first line is data; add the header line "
                         "t,acc1_x,acc1_y,acc1_z,gyr1_x,...,gyr2_z");
      }
      throw InputError(path, line, 0,
                       "missing column '" + cols[k] + "' in the header" + headerHint(names));
    }
    if (std::count(names.begin(), names.end(), cols[k]) > 1) {
      throw InputError(
          path, line,
          static_cast<long>(std::find(it + 1, names.end(), cols[k]) - names.begin()) + 1,
          "column '" + cols[k] + "' appears twice in the header");
    }
    file_col[k] = static_cast<long>(it - names.begin()) + 1;
  }
  return file_col;
}

void checkRowWidth(std::size_t have, std::size_t want, const std::string& path, long line) {
  if (have < want) {
    throw InputError(
        path, line, static_cast<long>(have) + 1,
        "truncated row: " + std::to_string(have) + " of " + std::to_string(want) + " columns");
  }
  if (have > want) {
    throw InputError(path, line, static_cast<long>(want) + 1,
                     "row has more columns than the header (" + std::to_string(want) + ")");
  }
}

double parseTrialCell(const char* b, const char* e, int k, const std::string& path, long line,
                      long column) {
  return parseFiniteCell(b, e, trialColumns()[static_cast<std::size_t>(k)], path, line, column);
}

namespace {

/// A trial from a pipe or FIFO (read once, row by row).
ImuTrial readTrialFromStream(const std::string& path, const TrialReadOptions& options,
                             TrialReadInfo* info) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, 0, 0, std::string("cannot open: ") + std::strerror(errno));
  TrialStreamReader reader(in, path, options);
  std::vector<TrialRow> rows;
  std::vector<long> lines;
  TrialRow row;
  while (reader.next(row)) {
    rows.push_back(row);
    lines.push_back(row.line);
  }
  if (rows.empty()) throw InputError(path, 0, 0, "no data rows after the header");
  if (rows.size() < options.min_samples) {
    throw InputError(path, lines.back(), 0,
                     "too few samples: " + std::to_string(rows.size()) + " (at least " +
                         std::to_string(options.min_samples) + " needed)");
  }
  ImuTrial trial = trialFromRows(rows, path);
  validateTiming(trial, lines, options, info, reader.timeColumn());
  return trial;
}

}  // namespace

ImuTrial readTrialCsv(const std::string& path, const TrialReadOptions& options,
                      TrialReadInfo* info) {
  {
    std::error_code ec;
    const auto st = std::filesystem::status(path, ec);
    if (!ec && std::filesystem::is_directory(st)) {
      throw InputError(path, 0, 0, "is a folder, not a trial CSV (batch runs folders)");
    }
    if (!ec && std::filesystem::exists(st) && !std::filesystem::is_regular_file(st)) {
      return readTrialFromStream(path, options, info);
    }
  }
  std::FILE* file = std::fopen(path.c_str(), "rb");
  if (!file) {
    throw InputError(path, 0, 0, std::string("cannot open file: ") + std::strerror(errno));
  }
  // Skip a UTF-8 byte-order mark (spreadsheet exports write one).
  unsigned char bom[3] = {0, 0, 0};
  const std::size_t got = std::fread(bom, 1, 3, file);
  if (!(got == 3 && bom[0] == 0xEF && bom[1] == 0xBB && bom[2] == 0xBF)) std::rewind(file);

  const HeaderScan header = scanHeader(path);
  if (header.line == 0) {
    std::fclose(file);
    throw InputError(path, 0, 0,
                     "empty file: no header and no data (expected a header line "
                     "with t, acc1_x, ..., gyr2_z)");
  }
  // 1-based file column of each required field, for messages.
  std::vector<long> file_col;
  try {
    file_col = mapTrialHeader(header.names, path, header.line);
  } catch (...) {
    std::fclose(file);
    throw;
  }
  const double acc_scale = unitScale(options.acc_unit);
  const double gyr_scale = unitScale(options.gyr_unit);

  ImuTrial trial;
  trial.source = path;
  // 13 values per row, converted. Reserved from the file size (a row has at
  // least 26 characters), so it never grows; untouched pages cost nothing.
  std::vector<double> buf;
  {
    std::error_code ec;
    const auto bytes = std::filesystem::file_size(path, ec);
    buf.reserve(13 * (ec ? 1024 : static_cast<std::size_t>(bytes / 26 + 16)));
  }
  std::vector<long> lines;
  lines.reserve(buf.capacity() / 13);
  try {
    TrialReader reader(path, file);  // takes ownership of `file`
    reader.read_header(io::ignore_extra_column, "t", "acc1_x", "acc1_y", "acc1_z", "gyr1_x",
                       "gyr1_y", "gyr1_z", "acc2_x", "acc2_y", "acc2_z", "gyr2_x", "gyr2_y",
                       "gyr2_z");
    char* cell[kTrialColumns];
    while (reader.read_row(cell[0], cell[1], cell[2], cell[3], cell[4], cell[5], cell[6], cell[7],
                           cell[8], cell[9], cell[10], cell[11], cell[12])) {
      const long line = static_cast<long>(reader.get_file_line());
      for (int k = 0; k < kTrialColumns; ++k) {
        const char* b = cell[k];
        const double v = parseTrialCell(b, b + std::strlen(b), k, path, line, file_col[k]);
        const bool gyro = (k - 1) % 6 >= 3;
        buf.push_back(k == 0 ? v
                             : sensorValue(v, gyro ? gyr_scale : acc_scale, gyro,
                                           trialColumns()[static_cast<std::size_t>(k)], path, line,
                                           file_col[k]));
      }
      lines.push_back(line);
    }
  } catch (const io::error::too_few_columns& e) {
    const std::string text = readFileLine(path, e.file_line);
    if (const auto nul = text.find('\0'); nul != std::string::npos) {
      const long field = static_cast<long>(std::count(text.begin(), text.begin() + nul, ',')) + 1;
      throw InputError(path, e.file_line, field,
                       "NUL byte: binary data in a text file (a damaged copy?)");
    }
    const long have = static_cast<long>(splitFields(text).size());
    throw InputError(path, e.file_line, have + 1,
                     "truncated row: " + std::to_string(have) + " of " +
                         std::to_string(header.names.size()) + " columns");
  } catch (const io::error::too_many_columns& e) {
    throw InputError(
        path, e.file_line, static_cast<long>(header.names.size()) + 1,
        "row has more columns than the header (" + std::to_string(header.names.size()) + ")");
  } catch (const io::error::header_missing&) {
    throw InputError(path, 0, 0, "empty file: no header");
  } catch (const io::error::line_length_limit_exceeded& e) {
    throw InputError(path, e.file_line, 0, "line too long (binary file?)");
  } catch (const io::error::can_not_open_file&) {
    throw InputError(path, 0, 0, "cannot open file");
  } catch (const io::error::base& e) {
    throw InputError(path, 0, 0, std::string("cannot read CSV: ") + e.what());
  }

  const std::size_t n = lines.size();
  if (n == 0) {
    throw InputError(path, header.line + 1, 0, "no data rows after the header");
  }
  trial.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    const double* r = &buf[13 * i];
    const auto c = static_cast<Eigen::Index>(i);
    trial.t[i] = r[0];
    trial.acc1.col(c) << r[1], r[2], r[3];
    trial.gyr1.col(c) << r[4], r[5], r[6];
    trial.acc2.col(c) << r[7], r[8], r[9];
    trial.gyr2.col(c) << r[10], r[11], r[12];
  }
  if (n < options.min_samples) {
    throw InputError(path, lines.back(), 0,
                     "too few samples: " + std::to_string(n) + " (at least " +
                         std::to_string(options.min_samples) + " needed)");
  }
  validateTiming(trial, lines, options, info, file_col[0]);
  return trial;
}

namespace {

/// Linear interpolation of the time stamps and all channels onto a uniform
/// grid with step dt.
void resampleUniform(std::vector<double>& t, const std::vector<Eigen::Matrix3Xd*>& channels,
                     double dt) {
  const std::size_t n_old = t.size();
  const double t0 = t.front();
  const auto n_new = static_cast<std::size_t>(std::floor((t.back() - t0) / dt + 1e-9)) + 1;
  std::vector<double> t_new(n_new);
  std::vector<Eigen::Matrix3Xd> out(channels.size(), Eigen::Matrix3Xd(3, static_cast<Eigen::Index>(n_new)));
  std::size_t j = 0;
  for (std::size_t i = 0; i < n_new; ++i) {
    const double ti = t0 + static_cast<double>(i) * dt;
    while (j + 2 < n_old && t[j + 1] <= ti) ++j;
    const double w = std::clamp((ti - t[j]) / (t[j + 1] - t[j]), 0.0, 1.0);
    const auto a = static_cast<Eigen::Index>(j), b = a + 1, c = static_cast<Eigen::Index>(i);
    t_new[i] = ti;
    for (std::size_t m = 0; m < channels.size(); ++m) {
      out[m].col(c) = (1 - w) * channels[m]->col(a) + w * channels[m]->col(b);
    }
  }
  t = std::move(t_new);
  for (std::size_t m = 0; m < channels.size(); ++m) *channels[m] = std::move(out[m]);
}

}  // namespace

void validateTiming(ImuTrial& trial, const std::vector<long>& lines,
                    const TrialReadOptions& options, TrialReadInfo* info, long time_column) {
  trial.rate_hz = validateTiming(trial.t, {&trial.acc1, &trial.gyr1, &trial.acc2, &trial.gyr2},
                                 trial.source, lines, options, info, time_column);
}

double validateTiming(std::vector<double>& t, const std::vector<Eigen::Matrix3Xd*>& channels,
                      const std::string& path, const std::vector<long>& lines,
                      const TrialReadOptions& options, TrialReadInfo* info, long time_column) {
  const std::size_t n = t.size();
  auto lineOf = [&](std::size_t i) { return i < lines.size() ? lines[i] : 0L; };
  for (std::size_t i = 1; i < n; ++i) {
    if (!(t[i] > t[i - 1])) {
      throw InputError(path, lineOf(i), time_column,
                       "time is not strictly increasing: t = " + shortNumber(t[i]) +
                           " s after t = " + shortNumber(t[i - 1]) + " s (line " +
                           std::to_string(lineOf(i - 1)) + ")");
    }
  }
  std::vector<double> dts(n - 1);
  for (std::size_t i = 1; i < n; ++i) dts[i - 1] = t[i] - t[i - 1];
  std::vector<double> sorted = dts;
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  // Nominal step: the mean of the steps near the median (robust to gaps, and
  // unbiased under jitter where the median alone can pick one of two modes).
  const double median = sorted[sorted.size() / 2];
  double sum = 0.0;
  std::size_t count = 0;
  for (double s : dts) {
    if (s > 0.5 * median && s < 1.5 * median) {
      sum += s;
      ++count;
    }
  }
  const double dt = count > 0 ? sum / static_cast<double>(count) : median;
  const double rate_hz = 1.0 / dt;
  if (dt > 1.0) {
    throw InputError(path, lineOf(1), time_column,
                     "the time steps give " + shortNumber(rate_hz) +
                         " Hz, implausible for an IMU: the time column must be in seconds "
                         "(milliseconds or microseconds?)");
  }

  std::size_t bad = 0;
  for (std::size_t i = 1; i < n; ++i) {
    const double step = dts[i - 1];
    if (std::abs(step - dt) <= options.time_tolerance * dt) continue;
    ++bad;
    // Interpolating more than a second (or 100 samples) invents motion, and a
    // far-off time stamp would make the grid as large as memory.
    if (options.resample && step > std::max(1.0, 100.0 * dt)) {
      throw InputError(path, lineOf(i), time_column,
                       "gap in time of " + shortNumber(step) + " s after t = " +
                           shortNumber(t[i - 1]) + " s (line " +
                           std::to_string(lineOf(i - 1)) +
                           "): too long to interpolate (at most 1 s or 100 samples); split the "
                           "trial there");
    }
    if (options.resample) continue;
    const std::string where = " between t = " + shortNumber(t[i - 1]) + " s (line " +
                              std::to_string(lineOf(i - 1)) +
                              ") and t = " + shortNumber(t[i]) + " s";
    if (step > dt) {
      // (As a double: a far-off time stamp made lround overflow, found by
      // fuzz_trial_arrays.)
      const double missing = std::max(1.0, std::round(step / dt) - 1.0);
      throw InputError(path, lineOf(i), time_column,
                       "gap in time of " + shortNumber(step) + " s (about " +
                           shortNumber(missing) + " samples missing at " +
                           shortNumber(rate_hz) + " Hz)" + where +
                           "; interpolate onto a regular grid (resample)",
                       Setting::Resample);
    }
    throw InputError(path, lineOf(i), time_column,
                     "irregular sampling: time step " + shortNumber(step) +
                         " s against the trial's " + shortNumber(dt) + " s" + where +
                         " (tolerance " + shortNumber(100 * options.time_tolerance) +
                         " %); interpolate onto a regular grid (resample)",
                     Setting::Resample);
  }
  if (info) info->resampled_gaps = bad;
  if (options.resample && bad > 0) resampleUniform(t, channels, dt);
  return rate_hz;
}

}  // namespace jointkin
