#include "jointkin/io/opensim.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>

#include "jointkin/error.hpp"
#include "jointkin/io/output_file.hpp"
#include "jointkin/io/text_file.hpp"

namespace jointkin {

std::string formatOpenSimMotion(const std::string& name, const std::vector<double>& t,
                                const std::vector<std::string>& names,
                                const std::vector<std::vector<double>>& columns) {
  std::string out = name + "\nversion=1\nnRows=" + std::to_string(t.size()) +
                    "\nnColumns=" + std::to_string(names.size() + 1) +
                    "\ninDegrees=yes\nendheader\ntime";
  for (const auto& n : names) out += "\t" + n;
  out += '\n';
  out.reserve(out.size() + t.size() * (16 + 16 * names.size()));
  for (std::size_t k = 0; k < t.size(); ++k) {
    appendNumber(out, t[k], 12);
    for (const auto& c : columns) {
      out += '\t';
      appendNumber(out, c[k] + 0.0, 12);
    }
    out += '\n';
  }
  return out;
}

std::string formatOpenSenseOrientations(double rate_hz, const std::vector<double>& t,
                                        const std::vector<std::string>& names,
                                        const std::vector<std::vector<Quat>>& q) {
  char rate[64];
  std::snprintf(rate, sizeof rate, "%.6f", rate_hz);
  std::string out = std::string("DataRate=") + rate +
                    "\nDataType=Quaternion\nversion=3\nOpenSimVersion=4.1\nendheader\ntime";
  for (const auto& n : names) out += "\t" + n;
  out += '\n';
  out.reserve(out.size() + t.size() * (16 + 64 * names.size()));
  for (std::size_t k = 0; k < t.size(); ++k) {
    appendNumber(out, t[k], 12);
    for (const auto& col : q) {
      out += '\t';
      const auto c = quatToWxyz(positiveW(col[k].normalized()));
      for (int i = 0; i < 4; ++i) {
        if (i > 0) out += ',';
        appendNumber(out, c[static_cast<std::size_t>(i)] + 0.0, 15);
      }
    }
    out += '\n';
  }
  return out;
}

namespace {

/// Text for an XML element's content (&, <, > escaped).
std::string xmlText(const std::string& v) {
  std::string out;
  for (const char c : v) {
    if (c == '&') out += "&amp;";
    else if (c == '<') out += "&lt;";
    else if (c == '>') out += "&gt;";
    else out += c;
  }
  return out;
}

// jointkin's levelled frame has z up; OpenSim's ground has y up: -90 deg
// about X (the rotation OpenSense's examples give for z-up sensor frames).
constexpr const char* kZUpToOpenSim = "-1.5707963267948966 0 0";

}  // namespace

std::string formatImuPlacerSetup(const OpenSenseSetup& s) {
  return "<?xml version=\"1.0\" encoding=\"UTF-8\" ?>\n"
         "<OpenSimDocument Version=\"40000\">\n"
         "\t<IMUPlacer>\n"
         "\t\t<!--Written by jointkin: opensense -C this file. The model to calibrate (its default pose faces +X, upright).-->\n"
         "\t\t<model_file>" + xmlText(s.model_file) + "</model_file>\n"
         "\t\t<!--No heading correction: the orientations face +X at the calibration row already.-->\n"
         "\t\t<base_imu_label></base_imu_label>\n"
         "\t\t<base_heading_axis></base_heading_axis>\n"
         "\t\t<!--The orientations' frame (jointkin's) has z up, OpenSim's y.-->\n"
         "\t\t<sensor_to_opensim_rotations>" + std::string(kZUpToOpenSim) + "</sensor_to_opensim_rotations>\n"
         "\t\t<!--One row: the knee calibration's upright pose.-->\n"
         "\t\t<orientation_file_for_calibration>" + xmlText(s.calibration_orientations) +
         "</orientation_file_for_calibration>\n"
         "\t\t<output_model_file>" + xmlText(s.calibrated_model_file) + "</output_model_file>\n"
         "\t</IMUPlacer>\n"
         "</OpenSimDocument>\n";
}

std::string formatImuIkSetup(const OpenSenseSetup& s) {
  std::string range;
  appendNumber(range, s.t_begin, 12);
  range += ' ';
  appendNumber(range, s.t_end, 12);
  return "<?xml version=\"1.0\" encoding=\"UTF-8\" ?>\n"
         "<OpenSimDocument Version=\"40000\">\n"
         "\t<IMUInverseKinematicsTool>\n"
         "\t\t<!--Written by jointkin: opensense -IK this file, after opensense -C with the placer's setup.-->\n"
         "\t\t<sensor_to_opensim_rotations>" + std::string(kZUpToOpenSim) + "</sensor_to_opensim_rotations>\n"
         "\t\t<time_range>" + range + "</time_range>\n"
         "\t\t<model_file>" + xmlText(s.calibrated_model_file) + "</model_file>\n"
         "\t\t<orientations_file>" + xmlText(s.orientations) + "</orientations_file>\n"
         "\t\t<results_directory>.</results_directory>\n"
         "\t\t<output_motion_file>" + xmlText(s.output_motion_file) + "</output_motion_file>\n"
         "\t</IMUInverseKinematicsTool>\n"
         "</OpenSimDocument>\n";
}

SubjectHeading subjectHeading(const Quat& q_LG, const std::vector<Quat>& q_GS_femur, const Quat& q_SF,
                              double pose_begin_s, double pose_end_s, double t0, double rate_hz) {
  SubjectHeading h;
  if (q_GS_femur.empty()) return h;
  const double t_pose = 0.5 * (pose_begin_s + pose_end_s);
  h.k_pose = static_cast<std::size_t>(std::clamp(std::lround((t_pose - t0) * rate_hz), 0L,
                                                 static_cast<long>(q_GS_femur.size()) - 1));
  const Vec3 anterior = q_LG * q_GS_femur[h.k_pose] * (q_SF * Vec3::UnitX());
  h.turn_rad = -std::atan2(anterior.y(), anterior.x());
  h.q_OL = Quat(Eigen::AngleAxisd(h.turn_rad, Vec3::UnitZ()));
  return h;
}

OpenSimTable readOpenSimTable(const std::string& path) {
  std::ifstream in = openInputFile(path);
  OpenSimTable tab;
  tab.path = path;
  std::string line;
  long n = 0;
  bool ended = false;
  while (readLineLimited(in, line, n + 1, path)) {
    ++n;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line == "endheader") {
      ended = true;
      break;
    }
    const auto eq = line.find('=');
    if (eq == std::string::npos) {
      if (n == 1) tab.name = line;
      continue;
    }
    tab.header[line.substr(0, eq)] = line.substr(eq + 1);
  }
  if (!ended) throw InputError(path, n, 0, "no 'endheader' line");
  if (!readLineLimited(in, line, n + 1, path)) throw InputError(path, n, 0, "no column labels after 'endheader'");
  ++n;
  tab.labels = splitFields(line, '\t');
  if (tab.labels.empty() || tab.labels[0] != "time") {
    throw InputError(path, n, 1, "the first column label must be 'time'");
  }
  while (readLineLimited(in, line, n + 1, path)) {
    ++n;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) continue;
    auto f = splitFields(line, '\t');
    if (f.size() != tab.labels.size()) {
      throw InputError(path, n, 0,
                       std::to_string(f.size()) + " cells for " + std::to_string(tab.labels.size()) +
                           " column labels");
    }
    tab.rows.push_back(std::move(f));
    tab.row_lines.push_back(n);
  }
  const auto it = tab.header.find("nRows");
  if (it != tab.header.end() && it->second != std::to_string(tab.rows.size())) {
    throw InputError(path, 0, 0, "nRows=" + it->second + " but " + std::to_string(tab.rows.size()) + " rows");
  }
  return tab;
}

namespace {

std::size_t column(const OpenSimTable& tab, const std::string& label) {
  for (std::size_t j = 0; j < tab.labels.size(); ++j) {
    if (tab.labels[j] == label) return j;
  }
  throw InputError(tab.path, 0, 0, "no column '" + label + "'");
}

}  // namespace

std::vector<double> OpenSimTable::numbers(const std::string& label) const {
  const std::size_t j = column(*this, label);
  std::vector<double> v;
  v.reserve(rows.size());
  for (std::size_t r = 0; r < rows.size(); ++r) {
    const std::string& c = rows[r][j];
    v.push_back(parseFiniteCell(c.data(), c.data() + c.size(), label, path,
                                row_lines[r], static_cast<long>(j) + 1));
  }
  return v;
}

std::vector<Quat> OpenSimTable::quaternions(const std::string& label) const {
  const std::size_t j = column(*this, label);
  std::vector<Quat> v;
  v.reserve(rows.size());
  for (std::size_t r = 0; r < rows.size(); ++r) {
    const auto parts = splitFields(rows[r][j], ',');
    if (parts.size() != 4) {
      throw InputError(path, row_lines[r], static_cast<long>(j) + 1,
                       "a quaternion cell needs w,x,y,z");
    }
    double w[4];
    for (int i = 0; i < 4; ++i) {
      const std::string& p = parts[static_cast<std::size_t>(i)];
      w[i] = parseFiniteCell(p.data(), p.data() + p.size(), label, path, row_lines[r],
                             static_cast<long>(j) + 1);
    }
    v.push_back(quatFromWxyz(w));
  }
  return v;
}

Quat levellingRotation(const std::vector<const Eigen::Matrix3Xd*>& acc,
                       const std::vector<const std::vector<Quat>*>& q_GS) {
  Vec3 up = Vec3::Zero();
  for (std::size_t i = 0; i < acc.size() && i < q_GS.size(); ++i) {
    const std::size_t n = std::min(static_cast<std::size_t>(acc[i]->cols()), q_GS[i]->size());
    for (std::size_t k = 0; k < n; ++k) {
      up += (*q_GS[i])[k] * Vec3(acc[i]->col(static_cast<Eigen::Index>(k)));
    }
  }
  if (!(up.norm() > 0) || !up.allFinite()) return Quat::Identity();
  return Quat::FromTwoVectors(up.normalized(), Vec3::UnitZ()).normalized();
}

Quat levellingRotation(const ImuTrial& trial, const std::vector<Quat>& q_GS1,
                       const std::vector<Quat>& q_GS2) {
  return levellingRotation({&trial.acc1, &trial.acc2}, {&q_GS1, &q_GS2});
}

std::string openSimImuName(const std::string& sensor) {
  // The segment words of jointkin's limb and common names, mapped to the
  // bodies of OpenSim's lower-limb models (Rajagopal et al. 2015).
  static const std::pair<const char*, const char*> kBodies[] = {
      {"thigh", "femur"}, {"shank", "tibia"}, {"foot", "calcn"}};
  for (const auto& [word, body] : kBodies) {
    const std::string w = word;
    if (sensor.compare(0, w.size(), w) == 0) return body + sensor.substr(w.size()) + "_imu";
  }
  return sensor + "_imu";
}

}  // namespace jointkin
