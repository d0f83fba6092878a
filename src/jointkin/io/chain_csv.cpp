#include "jointkin/io/chain_csv.hpp"

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "jointkin/error.hpp"
#include "jointkin/io/text_file.hpp"

namespace jointkin {

std::vector<std::string> chainColumns(const std::string& sensor) {
  std::vector<std::string> c;
  for (const char* kind : {"acc_", "gyr_"}) {
    for (const char* axis : {"_x", "_y", "_z"}) c.push_back(kind + sensor + axis);
  }
  return c;
}

std::vector<std::string> chainSensorNames(const std::vector<std::string>& header) {
  std::vector<std::string> names;
  for (const auto& h : header) {
    for (const char* kind : {"acc_", "gyr_"}) {
      if (h.size() > 6 && h.compare(0, 4, kind) == 0 && h[h.size() - 2] == '_' &&
          (h.back() == 'x' || h.back() == 'y' || h.back() == 'z')) {
        const std::string n = h.substr(4, h.size() - 6);
        if (std::find(names.begin(), names.end(), n) == names.end()) names.push_back(n);
      }
    }
  }
  return names;
}

bool isChainHeader(const std::vector<std::string>& header) {
  return !chainSensorNames(header).empty() &&
         std::find(header.begin(), header.end(), "acc1_x") == header.end();
}

bool isChainCsv(const std::string& path) {
  // Regular files only: a pipe or FIFO is read once, and peeking at its
  // header would take it from the reader.
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) return false;
  std::ifstream in(path, std::ios::binary);
  if (!in) return false;
  long line = 0;
  try {
    return isChainHeader(readHeaderFields(in, line, path));
  } catch (const InputError&) {
    return false;
  }
}

ChainTrial readChainCsv(const std::string& path, const TrialReadOptions& options) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, 0, 0, std::string("cannot open file: ") + std::strerror(errno));
  long line = 0;
  const std::vector<std::string> header = readHeaderFields(in, line, path);
  if (header.empty()) throw InputError(path, 0, 0, "empty file: no header and no data");
  const long header_line = line;
  ChainTrial tr;
  tr.source = path;
  tr.names = chainSensorNames(header);
  if (tr.names.size() < 2) {
    throw InputError(path, header_line, 0,
                     "a chain trial needs columns acc_NAME_x ... gyr_NAME_z for at least two "
                     "sensors (found " + std::to_string(tr.names.size()) + ")");
  }
  // Column of t, then of each sensor's six channels (0-based).
  auto column = [&](const std::string& name) {
    const auto it = std::find(header.begin(), header.end(), name);
    if (it == header.end()) {
      throw InputError(path, header_line, 0, "missing column '" + name + "' in the header");
    }
    if (std::count(header.begin(), header.end(), name) > 1) {
      throw InputError(path, header_line,
                       static_cast<long>(std::find(it + 1, header.end(), name) - header.begin()) + 1,
                       "column '" + name + "' appears twice in the header");
    }
    return static_cast<std::size_t>(it - header.begin());
  };
  const std::size_t t_col = column("t");
  std::vector<std::size_t> cols;
  std::vector<std::string> col_names;
  for (const auto& n : tr.names) {
    for (const std::string& c : chainColumns(n)) {
      col_names.push_back(c);
      cols.push_back(column(c));
    }
  }
  const double acc_scale = unitScale(options.acc_unit), gyr_scale = unitScale(options.gyr_unit);
  const std::size_t N = tr.names.size();
  std::vector<std::vector<double>> data(6 * N);
  std::vector<long> lines;
  std::vector<std::string_view> f;
  std::string text;
  while (nextContentLine(in, text, line, path)) {
    splitFieldViews(text, ',', f);
    checkRowWidth(f.size(), header.size(), path, line);
    const std::string_view tv = f[t_col];
    tr.t.push_back(parseFiniteCell(tv.data(), tv.data() + tv.size(), "t", path, line,
                                   static_cast<long>(t_col) + 1));
    for (std::size_t c = 0; c < cols.size(); ++c) {
      const std::string_view v = f[cols[c]];
      const long colno = static_cast<long>(cols[c]) + 1;
      const double x = parseFiniteCell(v.data(), v.data() + v.size(), col_names[c], path, line, colno);
      const bool gyro = (c % 6) >= 3;
      data[c].push_back(sensorValue(x, gyro ? gyr_scale : acc_scale, gyro, col_names[c], path, line, colno));
    }
    lines.push_back(line);
  }
  if (tr.t.empty()) throw InputError(path, header_line, 0, "no data rows after the header");
  if (tr.t.size() < options.min_samples) {
    throw InputError(path, lines.back(), 0,
                     "too few samples: " + std::to_string(tr.t.size()) + " (at least " +
                         std::to_string(options.min_samples) + " needed)");
  }
  const auto n = static_cast<Eigen::Index>(tr.t.size());
  for (std::size_t i = 0; i < N; ++i) {
    Eigen::Matrix3Xd a(3, n), g(3, n);
    for (Eigen::Index k = 0; k < n; ++k) {
      for (int ax = 0; ax < 3; ++ax) {
        a(ax, k) = data[6 * i + ax][static_cast<std::size_t>(k)];
        g(ax, k) = data[6 * i + 3 + ax][static_cast<std::size_t>(k)];
      }
    }
    tr.acc.push_back(std::move(a));
    tr.gyr.push_back(std::move(g));
  }
  data.clear();
  // Timing as for two sensors (one checker, every sensor resampled with t).
  std::vector<Eigen::Matrix3Xd*> channels;
  for (std::size_t i = 0; i < N; ++i) {
    channels.push_back(&tr.acc[i]);
    channels.push_back(&tr.gyr[i]);
  }
  tr.rate_hz = validateTiming(tr.t, channels, path, lines, options, nullptr, static_cast<long>(t_col) + 1);
  return tr;
}

}  // namespace jointkin
