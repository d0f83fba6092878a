#include "jointkin/io/trial_writer.hpp"

#include <vector>

#include "jointkin/io/chain_csv.hpp"
#include "jointkin/io/output_file.hpp"
#include "jointkin/io/trial_csv.hpp"

namespace jointkin {

namespace {

/// CSV rows: t + offset, then the columns of each matrix in turn.
std::string formatRows(const std::vector<double>& t, const std::string& header, double time_offset,
                       const std::vector<const Eigen::Matrix3Xd*>& blocks) {
  std::string csv;
  csv.reserve(t.size() * (16 + 45 * blocks.size()) + header.size());
  csv = header;
  for (std::size_t k = 0; k < t.size(); ++k) {
    const auto c = static_cast<Eigen::Index>(k);
    appendNumber(csv, t[k] + time_offset, 12);
    for (const Eigen::Matrix3Xd* m : blocks) {
      for (int a = 0; a < 3; ++a) {
        csv += ',';
        appendNumber(csv, (*m)(a, c), 10);
      }
    }
    csv += '\n';
  }
  return csv;
}

}  // namespace

std::string formatTrialCsv(const ImuTrial& tr) {
  return formatRows(
      tr.t, "t,acc1_x,acc1_y,acc1_z,gyr1_x,gyr1_y,gyr1_z,acc2_x,acc2_y,acc2_z,gyr2_x,gyr2_y,gyr2_z\n",
      0.0, {&tr.acc1, &tr.gyr1, &tr.acc2, &tr.gyr2});
}

std::string formatImuCsv(const ImuTrial& tr, int sensor, double time_offset_s) {
  return formatRows(tr.t, "t,acc_x,acc_y,acc_z,gyr_x,gyr_y,gyr_z\n", time_offset_s,
                    {sensor == 1 ? &tr.acc1 : &tr.acc2, sensor == 1 ? &tr.gyr1 : &tr.gyr2});
}

std::string formatQuaternionTable(
    const std::vector<double>& t, const std::vector<std::string>& names,
    const std::vector<std::vector<Quat>>& q, int digits,
    const std::vector<std::pair<std::string, std::vector<double>>>& extra) {
  std::string out = "t";
  for (const auto& n : names) {
    for (const char* c : {"_q_w", "_q_x", "_q_y", "_q_z"}) out += "," + n + c;
  }
  for (const auto& e : extra) out += "," + e.first;
  out += '\n';
  out.reserve(out.size() + t.size() * (14 + 4 * (digits + 4) * names.size()));
  for (std::size_t k = 0; k < t.size(); ++k) {
    appendNumber(out, t[k], 12);
    for (const auto& col : q) {
      for (double c : quatToWxyz(positiveW(col[k]))) {
        out += ',';
        appendNumber(out, c, digits);
      }
    }
    for (const auto& e : extra) {
      out += ',';
      appendNumber(out, e.second[k] + 0.0, digits);  // no "-0"
    }
    out += '\n';
  }
  return out;
}

std::string formatChainCsv(const ChainTrial& tr) {
  std::string header = "t";
  std::vector<const Eigen::Matrix3Xd*> blocks;
  for (std::size_t i = 0; i < tr.sensors(); ++i) {
    for (const std::string& c : chainColumns(tr.names[i])) header += "," + c;
    blocks.push_back(&tr.acc[i]);
    blocks.push_back(&tr.gyr[i]);
  }
  return formatRows(tr.t, header + "\n", 0.0, blocks);
}

}  // namespace jointkin
