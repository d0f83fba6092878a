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

ChainStreamReader::ChainStreamReader(std::istream& in, std::string name,
                                     const TrialReadOptions& options,
                                     std::vector<std::string> header, long header_line)
    : in_(in),
      name_(std::move(name)),
      header_(std::move(header)),
      line_(header_line),
      header_line_(header_line) {
  names_ = chainSensorNames(header_);
  for (const std::string& n : names_) {
    if (const std::string why = sensorNameProblem(n); !why.empty()) {
      const auto col = std::find(header_.begin(), header_.end(), "acc_" + n + "_x") - header_.begin();
      throw InputError(name_, header_line_, static_cast<long>(col) + 1, why);
    }
  }
  if (names_.size() < 2) {
    throw InputError(name_, header_line_, 0,
                     "a chain trial needs columns acc_NAME_x ... gyr_NAME_z for at least two "
                     "sensors (found " + std::to_string(names_.size()) + ")");
  }
  // Column of t, then of each sensor's six channels (0-based).
  auto column = [&](const std::string& c) {
    const auto it = std::find(header_.begin(), header_.end(), c);
    if (it == header_.end()) {
      throw InputError(name_, header_line_, 0, "missing column '" + c + "' in the header");
    }
    if (std::count(header_.begin(), header_.end(), c) > 1) {
      throw InputError(name_, header_line_,
                       static_cast<long>(std::find(it + 1, header_.end(), c) - header_.begin()) + 1,
                       "column '" + c + "' appears twice in the header");
    }
    return static_cast<std::size_t>(it - header_.begin());
  };
  t_col_ = column("t");
  for (const auto& n : names_) {
    for (const std::string& c : chainColumns(n)) {
      col_names_.push_back(c);
      cols_.push_back(column(c));
    }
  }
  acc_scale_ = unitScale(options.acc_unit);
  gyr_scale_ = unitScale(options.gyr_unit);
}

bool ChainStreamReader::next(double& t, std::vector<Vec3>& acc, std::vector<Vec3>& gyr, long& line) {
  if (!nextContentLine(in_, text_, line_, name_)) return false;
  splitFieldViews(text_, ',', fields_);
  checkRowWidth(fields_.size(), header_.size(), name_, line_);
  const std::string_view tv = fields_[t_col_];
  t = parseFiniteCell(tv.data(), tv.data() + tv.size(), "t", name_, line_, static_cast<long>(t_col_) + 1);
  const std::size_t N = names_.size();
  acc.resize(N);
  gyr.resize(N);
  for (std::size_t c = 0; c < cols_.size(); ++c) {
    const std::string_view v = fields_[cols_[c]];
    const long colno = static_cast<long>(cols_[c]) + 1;
    const double x = parseFiniteCell(v.data(), v.data() + v.size(), col_names_[c], name_, line_, colno);
    const bool gyro = (c % 6) >= 3;
    (gyro ? gyr : acc)[c / 6][static_cast<Eigen::Index>(c % 3)] =
        sensorValue(x, gyro ? gyr_scale_ : acc_scale_, gyro, col_names_[c], name_, line_, colno);
  }
  line = line_;
  return true;
}

ChainTrial readChainCsv(const std::string& path, const TrialReadOptions& options) {
  std::ifstream in = openInputFile(path);
  long line = 0;
  std::vector<std::string> header = readHeaderFields(in, line, path);
  if (header.empty()) throw InputError(path, 0, 0, "empty file: no header and no data");
  ChainStreamReader reader(in, path, options, std::move(header), line);
  ChainTrial tr;
  tr.source = path;
  tr.names = reader.names();
  const std::size_t N = tr.names.size();
  std::vector<std::vector<Vec3>> acc(N), gyr(N);
  std::vector<long> lines;
  double t = 0.0;
  std::vector<Vec3> a, g;
  while (reader.next(t, a, g, line)) {
    tr.t.push_back(t);
    for (std::size_t i = 0; i < N; ++i) {
      acc[i].push_back(a[i]);
      gyr[i].push_back(g[i]);
    }
    lines.push_back(line);
  }
  if (tr.t.empty()) throw InputError(path, reader.headerLine(), 0, "no data rows after the header");
  if (tr.t.size() < options.min_samples) {
    throw InputError(path, lines.back(), 0,
                     "too few samples: " + std::to_string(tr.t.size()) + " (at least " +
                         std::to_string(options.min_samples) + " needed)");
  }
  return chainTrialFromSamples(path, std::move(tr.names), std::move(tr.t), std::move(acc),
                               std::move(gyr), lines, options, reader.timeColumn());
}

ChainTrial chainTrialFromSamples(std::string source, std::vector<std::string> names,
                                 std::vector<double> t, std::vector<std::vector<Vec3>>&& acc,
                                 std::vector<std::vector<Vec3>>&& gyr,
                                 const std::vector<long>& lines, const TrialReadOptions& options,
                                 long time_column) {
  ChainTrial tr;
  tr.source = std::move(source);
  tr.names = std::move(names);
  tr.t = std::move(t);
  const std::size_t N = tr.names.size();
  const auto n = static_cast<Eigen::Index>(tr.t.size());
  for (std::size_t i = 0; i < N; ++i) {
    tr.acc.push_back(Eigen::Map<const Eigen::Matrix3Xd>(acc[i].data()->data(), 3, n));
    tr.gyr.push_back(Eigen::Map<const Eigen::Matrix3Xd>(gyr[i].data()->data(), 3, n));
    acc[i] = {};  // one copy of the samples at a time
    gyr[i] = {};
  }
  // Timing as for two sensors (one checker, every sensor resampled with t).
  std::vector<Eigen::Matrix3Xd*> channels;
  for (std::size_t i = 0; i < N; ++i) {
    channels.push_back(&tr.acc[i]);
    channels.push_back(&tr.gyr[i]);
  }
  tr.rate_hz = validateTiming(tr.t, channels, tr.source, lines, options, nullptr, time_column);
  return tr;
}

}  // namespace jointkin
