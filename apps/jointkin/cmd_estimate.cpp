// jointkin smooth | filter TRIAL.csv: joint angles (Opt.-algorithm 2 or
// Filt.-algorithm 1), written as the angles CSV of docs/conventions.md.
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <iostream>
#include <optional>
#include <tuple>

#include "common.hpp"
#include "jointkin/pairing/clock_offset.hpp"
#include "jointkin/error.hpp"
#include "jointkin/jointkin.hpp"
#include "jointkin/anatomy/gait_cycles.hpp"
#include "jointkin/chain/chain_estimator.hpp"
#include "jointkin/io/chain_csv.hpp"
#include "jointkin/io/imu_csv.hpp"
#include "jointkin/pairing/chain_pairing.hpp"
#include "jointkin/io/angles_csv.hpp"
#include "jointkin/io/opensim.hpp"
#include "jointkin/io/output_file.hpp"
#include "jointkin/io/text_file.hpp"

namespace jointkin::cli {

namespace {

struct EstimateOpts {
  TrialInput in;
  PipelineOptions p;
  std::vector<double> r1, r2, b1, b2;
  std::vector<double> acc_lag_ms;  ///< --acc-lag MS1,MS2 (given)
  bool as_delivered = false;       ///< --as-delivered
  std::string out, report, euler = "xyz", ref, plot, markdown;
  EvaluationOptions eval;
  bool online = false;
  bool force = false;  ///< --force: a --report may replace a file that is not a report
  bool anatomical = false, gait = false, any_pose = false;
  std::string side, calib_pose, format = "csv", knee_calibration;
  std::string chain, tree;  ///< smooth over N sensors: --chain a,b,c or --tree FILE
  std::string calibrate;    ///< --calibrate as given ("" = the default)
  bool max_rate_given = false;  ///< --max-rate given (a chain's default is 100 Hz)
  bool window_given = false;    ///< --window given (a chain's default is 240 s)
  bool calib_rate_given = false;  ///< --calib-rate given (a chain's own solve: 25 Hz)
  int chain_refits = ChainOptions::kFilterRefits;  ///< filter --refits (chains)
  std::vector<std::string> imus;  ///< --imu NAME=FILE per sensor (a chain from per-sensor files)
  std::vector<std::string> knees;  ///< --knee PARENT-CHILD: a chain's joints with anatomical angles
};

std::optional<Vec3> vec3(const std::vector<double>& v) {
  if (v.empty()) return std::nullopt;
  return Vec3(v[0], v[1], v[2]);
}

/// Default output: NAME_METHOD.csv (.mot for OpenSim) beside the trial.
std::string defaultOutput(const std::string& trial, const std::string& method,
                          const std::string& ext = ".csv") {
  namespace fs = std::filesystem;
  const fs::path p(trial);
  return (p.parent_path() / (p.stem().string() + "_" + method + ext)).string();
}

/// The angles CSV: -o, or the default beside the trial (TRIAL_METHOD.csv).
/// With --format opensim it is written too, and -o may name the .mot
/// instead (NAME.mot: the CSV is NAME.csv; OpenSim picks its reader by the
/// extension, so a .mot's text in NAME.csv was unreadable to it).
std::string outputPath(const EstimateOpts& o) {
  namespace fs = std::filesystem;
  if (!o.out.empty()) {
    if (o.format == "opensim" && fs::path(o.out).extension() == ".mot") {
      return fs::path(o.out).replace_extension(".csv").string();
    }
    return o.out;
  }
  return defaultOutput(o.in.path.empty() ? o.in.imu1 : o.in.path, o.p.method, ".csv");
}

/// --format opensim: the knee angles' .mot beside the angles CSV (NAME.mot).
std::string motPath(const EstimateOpts& o) {
  return std::filesystem::path(outputPath(o)).replace_extension(".mot").string();
}

/// --format opensim: the orientations file beside the .mot (NAME_orientations.sto).
std::string orientationsPath(const std::string& mot) {
  namespace fs = std::filesystem;
  const fs::path p(mot);
  return (p.parent_path() / (p.stem().string() + "_orientations.sto")).string();
}

/// --format opensim on two sensors: OpenSense's setup files beside the .mot
/// (NAME_imu_placer.xml, NAME_imu_ik.xml) and the one-row orientations the
/// placer calibrates on (NAME_calibration_orientations.sto).
struct OpenSensePaths {
  std::string calibration, placer, ik;
};
OpenSensePaths openSensePaths(const std::string& mot) {
  namespace fs = std::filesystem;
  const fs::path p(mot);
  auto beside = [&](const std::string& tail) { return (p.parent_path() / (p.stem().string() + tail)).string(); };
  return {beside("_calibration_orientations.sto"), beside("_imu_placer.xml"), beside("_imu_ik.xml")};
}

/// The knee calibration's options from the flags (checked; before reading
/// the trial). `side`: the knee's (a chain's knee may take it from its name).
KneeCalibrationOptions kneeOptions(const EstimateOpts& o, const std::string& side) {
  KneeCalibrationOptions k;
  k.side = parseSide(side);
  k.pose = parseCalibPose(o.calib_pose);
  k.still_s = o.in.static_seconds;
  k.require_upright = !o.any_pose;
  if (!o.knee_calibration.empty()) {
    k.given = kneeCalibrationFromJson(json::parseFile(o.knee_calibration), o.knee_calibration);
  }
  checkKneeCalibrationOptions(k);
  return k;
}

/// filter --online: trial CSV on stdin, angles CSV on stdout, row by row.
/// `p` holds the given r and biases (checked by runEstimate).
int runOnline(const EstimateOpts& o, const PipelineOptions& p, std::vector<std::string> header,
              long header_line) {
  if (!o.in.path.empty() && o.in.path != "-") {
    throw InputError(o.in.path, 0, 0, "--online reads standard input; give no TRIAL (or '-')");
  }
  if (!o.out.empty() && o.out != "-") {
    throw InputError(o.out, 0, 0, "--online writes standard output; leave out -o");
  }
  if (!o.acc_lag_ms.empty()) {
    // (Silently ignored before: the stream neither shifts nor estimates lags.)
    throw InputError("--acc-lag", 0, 0, "--acc-lag is for offline runs: the online filter neither applies nor estimates the lags");
  }
  const EulerSequence seq = EulerSequence::parse(o.euler);
  const StreamFilterOptions so = p.onlineStreamOptions();
  const std::string name = "<stdin>";
  std::string text = anglesCsvHeader(seq, true);
  auto write = [&]() {
    std::fwrite(text.data(), 1, text.size(), stdout);
    std::fflush(stdout);
    text.clear();
  };
  write();
  TrialStreamReader reader(std::cin, name, o.in.readOptions(), std::move(header), header_line);
  StreamFilter sf(so, name);
  // The rows' times, for the report (8 bytes a row: an hour at 100 Hz 2.9 MB).
  ImuTrial seen;
  seen.source = name;
  const auto t0 = std::chrono::steady_clock::now();
  filterStream(reader, sf, [&](const std::vector<AngleRow>& rows) {
    for (const auto& r : rows) {
      appendAnglesCsvRow(text, r.t, r.q_S1S2, seq, &r.sigma_rad);
      if (!o.report.empty()) seen.t.push_back(r.t);
    }
    write();
  });
  if (!o.report.empty()) {
    // Written once the stream has ended (none when it failed): the
    // calibration and start-up the stream found, the filter's statistics.
    PipelineResult res = streamFilterResult(sf, p, name);
    if (sf.calibration().heading_sigma) res.heading_sigma = sf.calibration().heading_sigma;
    seen.rate_hz = sf.calibration().rate_hz;
    res.times.solve = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const Json report = pipelineReport(seen, TrialCheck{}, p, res);
    writeFileAtomically(o.report, json::dump(report, 2) + "\n");
  }
  return 0;
}

/// A given vector of the command line (empty: not given), checked as the
/// library checks it, named by its flag.
void checkGivenVector(const std::vector<double>& v, const char* option, double max_norm,
                      const char* unit) {
  if (!v.empty()) jointkin::checkGivenVector(Vec3(v[0], v[1], v[2]), option, max_norm, unit);
}

/// The anatomical flags of two sensors or a chain: --anatomical not with
/// --online; without it, none of the flags that only work with it (a chain
/// also has --knee; --format opensim writes a chain's orientations anyway).
void checkAnatomicalFlags(const EstimateOpts& o, bool chain) {
  if (o.anatomical) {
    if (o.online) {
      throw InputError("--anatomical", 0, 0,
                       "--anatomical calibrates on the whole trial; it does not work with --online");
    }
    return;
  }
  const std::pair<const char*, bool> flags[] = {
      {"--side", !o.side.empty()},
      {"--calib-pose", !o.calib_pose.empty()},
      {"--gait", o.gait},
      {"--any-pose", o.any_pose},
      {"--knee-calibration", !o.knee_calibration.empty()},
      {"--format opensim", !chain && o.format == "opensim"},
      {"--knee", chain && !o.knees.empty()}};
  for (const auto& [flag, given] : flags) {
    if (given) throw InputError(flag, 0, 0, std::string(flag) + " needs --anatomical");
  }
}

/// "left" / "right" from a sensor name's suffix (_l, _left, _r, _right), or "".
std::string sideOfName(const std::string& name) {
  auto ends = [&](const std::string& x) {
    return name.size() > x.size() && name.compare(name.size() - x.size(), x.size(), x) == 0;
  };
  if (ends("_l") || ends("_left")) return "left";
  if (ends("_r") || ends("_right")) return "right";
  return "";
}

/// --report over an existing file that is not a smooth/filter report (a
/// simulation's PREFIX.json truth sidecar was lost so, docs/chain.md's
/// example): refused unless --force.
void checkReplacesAReport(const EstimateOpts& o) {
  std::error_code ec;
  if (o.force || o.report.empty() || o.report == "-" || !std::filesystem::is_regular_file(o.report, ec)) return;
  bool report = false;
  try {
    const Json v = json::parseFile(o.report);
    report = v.is_object() && v.contains("method") && v.contains("input");
  } catch (const InputError&) {
  }
  if (!report) {
    throw InputError(o.report, 0, 0,
                     "--report: the file exists and is not a smooth or filter report (a "
                     "simulation's sidecar?); refusing to replace it: name another file, or give "
                     "--force");
  }
}

/// Everything that can be checked before reading or computing: option
/// combinations, given values, outputs that would overwrite an input.
void checkEstimateOptions(const EstimateOpts& o) {
  if (o.calibrate == "pairs") {
    throw InputError("--calibrate", 0, 0,
                     "--calibrate pairs is for a chain trial (each joint calibrated as a pair); "
                     "two sensors: rb, r, b or none");
  }
  if ((!o.plot.empty() || !o.markdown.empty()) && o.ref.empty()) {
    throw InputError(o.plot.empty() ? "--markdown" : "--plot", 0, 0,
                     "--plot and --markdown need --ref (they compare with the reference)");
  }
  if (o.out == "-" && o.report == "-") {
    throw InputError("--report", 0, 0, "-o - and --report - would mix CSV and JSON on stdout");
  }
  if (o.anatomical && o.side.empty()) {
    throw InputError("--side", 0, 0,
                     "--anatomical needs --side left or right (ab/adduction and rotation change "
                     "sign between the knees)");
  }
  if (o.anatomical && !o.in.imu1.empty() && !o.in.imu2.empty()) {
    // Per-sensor files named thigh_l.csv, shank_l.csv say the side too.
    namespace fs = std::filesystem;
    const std::string a = sideOfName(fs::path(o.in.imu1).stem().string()),
                      b = sideOfName(fs::path(o.in.imu2).stem().string());
    if (a == b && !a.empty() && a != o.side) {
      throw InputError("--side", 0, 0,
                       "--side " + o.side + " contradicts the sensor files' names (" + o.in.imu1 +
                           ", " + o.in.imu2 + ": " + a +
                           "); ab/adduction and rotation would change sign");
    }
  }
  checkAnatomicalFlags(o, false);
  if (o.format == "opensim" && o.out == "-") {
    throw InputError("-o", 0, 0, "--format opensim writes two files; -o - is not possible");
  }
  if (!o.knees.empty()) {
    throw InputError("--knee", 0, 0, "--knee names a joint of a chain trial; two sensors are one knee (--anatomical)");
  }
  checkGivenVector(o.r1, "--r1", 2.0, "m");
  checkGivenVector(o.r2, "--r2", 2.0, "m");
  checkGivenVector(o.b1, "--acc-bias1", 5.0, "m/s^2");
  checkGivenVector(o.b2, "--acc-bias2", 5.0, "m/s^2");
  const bool opensim = o.format == "opensim" && (!o.in.path.empty() || !o.in.imu1.empty());
  const std::string mot = opensim ? motPath(o) : "";
  const std::string sto = opensim ? orientationsPath(mot) : "";
  const OpenSensePaths os = opensim ? openSensePaths(mot) : OpenSensePaths{};
  const bool to_file = !o.online && (!o.in.path.empty() || !o.in.imu1.empty());
  checkOutputs({{o.out.empty() ? "the default output" : "-o", to_file ? outputPath(o) : o.out},
                {"--report", o.report}, {"--markdown", o.markdown},
                {"--format opensim", mot}, {"--format opensim", sto},
                {"--format opensim", os.calibration}, {"--format opensim", os.placer},
                {"--format opensim", os.ik}},
               {o.in.path, o.in.imu1, o.in.imu2, o.ref, o.knee_calibration});
  if (!o.ref.empty() && !std::filesystem::is_regular_file(o.ref)) {
    throw InputError(o.ref, 0, 0, "--ref: no such file");
  }
  checkReplacesAReport(o);
}

/// The estimate's options from the flags: given r and biases (both or
/// neither), the still start and timing tolerance for the filter's start-up.
PipelineOptions pipelineOptions(const EstimateOpts& o) {
  PipelineOptions p = o.p;
  p.stream.static_s = o.in.static_seconds;  // the filter's own start-up, offline too
  p.stream.time_tolerance = o.in.time_tolerance;
  // The filter's calibration buffer (--online, --calib-seconds) is refined
  // by the smoother only when asked.
  p.stream.refine_in_window = !o.calibrate.empty();
  p.reinterpolate = !o.as_delivered;
  if (!o.acc_lag_ms.empty()) {
    p.acc_lag_s = std::pair<double, double>{1e-3 * o.acc_lag_ms.front(), 1e-3 * o.acc_lag_ms.back()};
  }
  p.r1 = vec3(o.r1);
  p.r2 = vec3(o.r2);
  if (p.r1.has_value() != p.r2.has_value()) {
    throw InputError(p.r1 ? "--r2" : "--r1", 0, 0, "give both --r1 and --r2, or neither");
  }
  p.acc_bias1 = vec3(o.b1);
  p.acc_bias2 = vec3(o.b2);
  if (p.acc_bias1.has_value() != p.acc_bias2.has_value()) {
    throw InputError(p.acc_bias1 ? "--acc-bias2" : "--acc-bias1", 0, 0,
                     "give both --acc-bias1 and --acc-bias2, or neither");
  }
  return p;
}

/// The .mot's coordinates of a knee: those of OpenSim's Rajagopal et al.
/// 2015 lower-limb model (knee_angle_r/_l, flexion positive) and two for
/// models with a 3-DoF knee.
std::vector<std::string> kneeCoordinates(Side side) {
  const std::string s = side == Side::Left ? "_l" : "_r";
  return {"knee_angle" + s, "knee_adduction" + s, "knee_rotation" + s};
}
constexpr const char* kKneeModel =
    "Rajagopal et al. 2015 (knee_angle flexion positive); knee_adduction and knee_rotation for "
    "models with a 3-DoF knee";
constexpr const char* kOpenSenseFrame =
    "levelled: z up (OpenSense: sensor_to_opensim_rotations -1.5707963 0 0)";
/// Two sensors: also turned about z (heading_turn_deg).
constexpr const char* kOpenSenseKneeFrame =
    "levelled: z up, the femur's anterior axis along +x at the knee calibration's pose "
    "(OpenSense: sensor_to_opensim_rotations -1.5707963 0 0)";

/// Columns j of rows (n x 3) as three columns.
std::vector<std::vector<double>> columnsOf(const std::vector<Vec3>& rows) {
  std::vector<std::vector<double>> cols(3, std::vector<double>(rows.size()));
  for (std::size_t k = 0; k < rows.size(); ++k) {
    for (int j = 0; j < 3; ++j) cols[static_cast<std::size_t>(j)][k] = rows[k][j];
  }
  return cols;
}

/// OpenSense's setup files for the orientations `q` of `sto_path` (beside
/// `mot_path`, openSensePaths) and the one row they calibrate on, the pose's
/// sample k_pose: appended to `files` (path, text); their paths in `v`.
void openSenseSetups(const std::string& mot_path, const std::string& sto_path, double rate_hz,
                     const std::vector<double>& t, const std::vector<std::string>& imus,
                     const std::vector<std::vector<Quat>>& q, std::size_t k_pose,
                     std::vector<std::pair<std::string, std::string>>& files, Json& v) {
  namespace fs = std::filesystem;
  auto name = [](const std::string& path) { return fs::path(path).filename().string(); };
  // OpenSense's placer takes its file's first row as the model's default
  // (upright) pose: the row of the knee calibration's pose alone.
  std::vector<std::vector<Quat>> row;
  for (const auto& col : q) row.push_back({col[k_pose]});
  const OpenSensePaths os = openSensePaths(mot_path);
  OpenSenseSetup setup;
  setup.calibrated_model_file = fs::path(mot_path).stem().string() + "_calibrated.osim";
  setup.calibration_orientations = name(os.calibration);
  setup.orientations = name(sto_path);
  setup.t_begin = t.front();
  setup.t_end = t.back();
  setup.output_motion_file = fs::path(mot_path).stem().string() + "_opensense_ik.mot";
  files.emplace_back(os.calibration, formatOpenSenseOrientations(rate_hz, {t[k_pose]}, imus, row));
  files.emplace_back(os.placer, formatImuPlacerSetup(setup));
  files.emplace_back(os.ik, formatImuIkSetup(setup));
  v["calibration_orientations"] = os.calibration;
  v["imu_placer_setup"] = os.placer;
  v["imu_ik_setup"] = os.ik;
}

/// --format opensim: the knee angles as a .mot (kneeCoordinates), and the
/// levelled sensor orientations as OpenSense's .sto. Both texts are made
/// before either file is written.
Json writeOpenSim(const ImuTrial& trial, const PipelineResult& res, const AnglesTable& table,
                  const KneeCalibration& kc, const std::string& mot_path) {
  const std::string s = kc.side == Side::Left ? "_l" : "_r";
  const std::vector<std::string> coords = kneeCoordinates(kc.side);
  const std::string mot =
      formatOpenSimMotion("jointkin knee angles", table.t, coords, columnsOf(table.anatomical_deg));
  const Quat q_LG = levellingRotation(trial, res.q_GS1, res.q_GS2);
  // The subject facing +X at the knee calibration's pose (subjectHeading).
  const SubjectHeading h = subjectHeading(q_LG, res.q_GS1, kc.q_S1F, kc.pose_begin_s, kc.pose_end_s,
                                          trial.t.front(), trial.rate_hz);
  std::vector<std::vector<Quat>> q(2);
  for (std::size_t k = 0; k < res.q_GS1.size(); ++k) {
    q[0].push_back(h.q_OL * q_LG * res.q_GS1[k]);
    q[1].push_back(h.q_OL * q_LG * res.q_GS2[k]);
  }
  const std::vector<std::string> imus = {"femur" + s + "_imu", "tibia" + s + "_imu"};
  const std::string sto = formatOpenSenseOrientations(trial.rate_hz, table.t, imus, q);
  const std::string sto_path = orientationsPath(mot_path);
  Json v = Json::object();
  std::vector<std::pair<std::string, std::string>> files = {{mot_path, mot}, {sto_path, sto}};
  openSenseSetups(mot_path, sto_path, trial.rate_hz, table.t, imus, q, h.k_pose, files, v);
  for (const auto& [path, text] : files) writeFileAtomically(path, text);
  v["motion"] = mot_path;
  v["orientations"] = sto_path;
  v["coordinates"] = coords;
  v["model"] = kKneeModel;
  v["imus"] = imus;
  v["q_LG"] = json::quat(positiveW(q_LG));
  v["heading_turn_deg"] = h.turn_rad * kDegPerRad;
  v["heading_time_s"] = trial.t[h.k_pose];
  v["frame"] = kOpenSenseKneeFrame;
  return v;
}

/// The chain's outputs: PREFIX_JOINT.csv per joint and PREFIX_orientations.csv.
std::string chainPrefix(const EstimateOpts& o, const std::vector<std::string>& files) {
  if (o.out.empty()) {
    const std::string d = defaultOutput(o.in.path.empty() ? files.front() : o.in.path, o.p.method);
    return d.substr(0, d.size() - 4);
  }
  const std::string& x = o.out;
  return x.size() > 4 && x.compare(x.size() - 4, 4, ".csv") == 0 ? x.substr(0, x.size() - 4) : x;
}

/// "a,b,c" from {a, b, c}.
std::string joined(const std::vector<std::string>& names) {
  std::string out;
  for (const auto& n : names) out += (out.empty() ? "" : ",") + n;
  return out;
}


/// A chain's knees for --anatomical: the --knee joints, or else every joint
/// from a thigh* (femur*) to a shank* (tibia*) sensor; each knee's side from
/// --side, or else from its sensors' names (thigh_l-shank_l: left).
std::vector<ChainKnee> chainKnees(const EstimateOpts& o, const std::vector<std::string>& names,
                                  const ChainSpec& spec) {
  std::vector<std::string> joints = o.knees;
  if (joints.empty()) {
    auto starts = [](const std::string& n, std::initializer_list<const char*> words) {
      for (const char* w : words) {
        if (n.rfind(w, 0) == 0) return true;
      }
      return false;
    };
    for (const ChainLink& l : spec.joints) {
      if (starts(names[l.parent], {"thigh", "femur"}) && starts(names[l.child], {"shank", "tibia"})) {
        joints.push_back(ChainSpec::jointName(names, l));
      }
    }
    if (joints.empty()) {
      throw InputError("--knee", 0, 0,
                       "--anatomical on a chain: no joint from a thigh* to a shank* sensor; name "
                       "the knees with --knee PARENT-CHILD");
    }
  }
  std::vector<ChainKnee> knees;
  std::vector<std::string> chain_joints;
  for (const ChainLink& l : spec.joints) chain_joints.push_back(ChainSpec::jointName(names, l));
  for (const std::string& j : joints) {
    if (std::find(chain_joints.begin(), chain_joints.end(), j) == chain_joints.end()) {
      throw InputError("--knee", 0, 0,
                       "'" + j + "' is not a joint of the chain (its joints: " + joined(chain_joints) + ")");
    }
    const auto dash = j.find('-');
    const std::string a = sideOfName(j.substr(0, dash)),
                      b = dash == std::string::npos ? "" : sideOfName(j.substr(dash + 1));
    const std::string named = a == b ? a : "";
    std::string side = o.side;
    if (!side.empty() && !named.empty() && side != named) {
      throw InputError("--side", 0, 0,
                       "knee '" + j + "': --side " + side + " contradicts its sensor names (" + named +
                           "); ab/adduction and rotation would change sign. Leave out --side (the "
                           "names give the side) or correct the names");
    }
    if (side.empty()) {
      side = named;
      if (side.empty()) {
        throw InputError("--side", 0, 0,
                         "knee '" + j + "': its sensor names do not say the side (_l or _r); give --side left or right");
      }
    }
    knees.push_back({j, kneeOptions(o, side)});
  }
  return knees;
}

/// A chain's OpenSim columns: the .sto's IMU per sensor and the .mot's
/// coordinates per knee; throws InputError (before the solve) when two
/// would share a name.
struct ChainOpenSimNames {
  std::vector<std::string> imus, coordinates;
};
ChainOpenSimNames chainOpenSimNames(const std::vector<std::string>& sensors,
                                    const std::vector<ChainKnee>& knees) {
  ChainOpenSimNames n;
  auto add = [](std::vector<std::string>& to, std::string name, const std::string& why) {
    if (std::find(to.begin(), to.end(), name) != to.end()) {
      throw InputError("--format opensim", 0, 0, why + " '" + name + "'");
    }
    to.push_back(std::move(name));
  };
  for (const std::string& s : sensors) add(n.imus, openSimImuName(s), "two sensors would both be the IMU (rename one)");
  for (const ChainKnee& k : knees) {
    for (std::string c : kneeCoordinates(k.options.side)) add(n.coordinates, c, "two knees of one side: the .mot has one");
  }
  return n;
}

/// --format opensim on a chain: PREFIX_orientations.sto (every sensor,
/// levelled, in OpenSense's layout) and, with anatomical knees, PREFIX.mot
/// of their angles; added to `files` (made before any is written).
Json chainOpenSimFiles(const ChainTrial& trial, const ChainAngles& res, const std::vector<ChainKnee>& knees,
                       const std::string& prefix, std::vector<std::pair<std::string, std::string>>& files) {
  const ChainOpenSimNames names = chainOpenSimNames(trial.names, knees);
  std::vector<const Eigen::Matrix3Xd*> acc;
  std::vector<const std::vector<Quat>*> q_GS;
  for (std::size_t i = 0; i < trial.sensors(); ++i) {
    acc.push_back(&trial.acc[i]);
    q_GS.push_back(&res.q_GS[i]);
  }
  const Quat q_LG = levellingRotation(acc, q_GS);
  // With knees: the subject facing +X at the first knee's calibration pose,
  // as for two sensors (subjectHeading; the same turn for every sensor).
  SubjectHeading h;
  const ChainJointAngles* first = nullptr;
  if (!knees.empty()) {
    const auto j = std::find_if(res.joints.begin(), res.joints.end(),
                                [&](const ChainJointAngles& x) { return x.name == knees.front().joint; });
    const auto femur = j == res.joints.end() ? trial.names.end()
                                             : std::find(trial.names.begin(), trial.names.end(), j->parent);
    if (femur != trial.names.end() && j->anatomical) {
      first = &*j;
      const KneeCalibration& kc = j->anatomical->calibration;
      h = subjectHeading(q_LG, res.q_GS[static_cast<std::size_t>(femur - trial.names.begin())], kc.q_S1F,
                         kc.pose_begin_s, kc.pose_end_s, trial.t.front(), trial.rate_hz);
    }
  }
  std::vector<std::vector<Quat>> q(trial.sensors());
  for (std::size_t i = 0; i < trial.sensors(); ++i) {
    q[i].reserve(res.q_GS[i].size());
    for (const Quat& x : res.q_GS[i]) q[i].push_back(h.q_OL * q_LG * x);
  }
  Json v = Json::object();
  const std::string sto = prefix + "_orientations.sto";
  files.emplace_back(sto, formatOpenSenseOrientations(trial.rate_hz, trial.t, names.imus, q));
  v["orientations"] = sto;
  v["imus"] = names.imus;
  if (!knees.empty()) {
    std::vector<std::vector<double>> cols;
    for (const ChainKnee& k : knees) {  // the order of names.coordinates
      const auto j = std::find_if(res.joints.begin(), res.joints.end(),
                                  [&](const ChainJointAngles& x) { return x.name == k.joint; });
      for (auto& c : columnsOf(j->anatomical->angles_deg)) cols.push_back(std::move(c));
    }
    const std::string mot = prefix + ".mot";
    files.emplace_back(mot, formatOpenSimMotion("jointkin knee angles", trial.t, names.coordinates, cols));
    v["motion"] = mot;
    v["coordinates"] = names.coordinates;
    v["model"] = kKneeModel;
    if (first) {
      openSenseSetups(mot, sto, trial.rate_hz, trial.t, names.imus, q, h.k_pose, files, v);
      v["heading_turn_deg"] = h.turn_rad * kDegPerRad;
      v["heading_time_s"] = trial.t[h.k_pose];
      v["heading_knee"] = first->name;
    }
  }
  v["q_LG"] = json::quat(positiveW(q_LG));
  v["frame"] = first ? kOpenSenseKneeFrame : kOpenSenseFrame;
  return v;
}

/// A chain's options from the command line.
ChainOptions chainOptions(const EstimateOpts& o) {
  ChainOptions co;
  co.method = o.p.method;
  co.pipeline = pipelineOptions(o);
  co.filter_refits = o.chain_refits;
  co.calib_s = o.online ? co.pipeline.onlineStreamOptions().calib_s : co.pipeline.stream.calib_s;
  if (!o.calibrate.empty()) co.calibrate = o.calibrate;
  if (o.max_rate_given) co.max_rate_hz = o.p.smoother.max_rate_hz;
  if (o.window_given) co.window_s = o.p.smoother.window_s;
  if (o.calib_rate_given) co.calibration_rate_hz = o.p.smoother.calibration_rate_hz;
  co.static_s = o.in.static_seconds;
  return co;
}

/// The options of the two-sensor problem, refused for a chain (runChain,
/// runChainStream) before any work; `extra`: the mode's own.
void refuseForChain(const EstimateOpts& o,
                    std::vector<std::tuple<const char*, bool, const char*>> extra = {}) {
  const char* two = "is for two sensors, not a chain trial";
  std::vector<std::tuple<const char*, bool, const char*>> refused = {
      {"--imu1/--imu2", !o.in.imu1.empty() || !o.in.imu2.empty(), two},
      {"--r1/--r2", !o.r1.empty() || !o.r2.empty(), two},
      {"--acc-bias1/--acc-bias2", !o.b1.empty() || !o.b2.empty(), two},
      {"--knee-calibration", !o.knee_calibration.empty(), two},
      // (Silently ignored before: exit 0 with the lags neither applied nor estimated.)
      {"--acc-lag", !o.acc_lag_ms.empty(), "is for two-sensor trials (a chain's lags are neither estimated nor applied)"}};
  refused.insert(refused.end(), extra.begin(), extra.end());
  for (const auto& [flag, set, why] : refused) {
    if (set) throw InputError(flag, 0, 0, std::string(flag) + " " + why);
  }
}

/// filter --online with a chain trial on standard input: the chain filter
/// as a stream (ChainStreamFilter), one wide CSV row per sample on standard
/// output (t, then per joint NAME_q_w..z, its Euler angles and sigmas).
int runChainStream(const EstimateOpts& o, std::vector<std::string> header, long header_line) {
  refuseForChain(o, {{"--ref", !o.ref.empty(), "scores a file; score the stream's output later with evaluate"},
                     {"--plot", !o.plot.empty(), "draws a file's angles; not a stream's"},
                     {"--markdown", !o.markdown.empty(), "needs --ref"},
                     {"--report", !o.report.empty(), "is not written for a stream (its calibration is in the log)"},
                     {"--format opensim", o.format == "opensim", "writes files; not a stream"},
                     {"-o", !o.out.empty() && o.out != "-", "with --online: the stream is written to standard output; leave it out"}});
  if (!o.chain.empty() && !o.tree.empty()) throw InputError("--tree", 0, 0, "give --chain or --tree, not both");
  const std::string name = "<stdin>";
  ChainStreamReader reader(std::cin, name, o.in.readOptions(), std::move(header), header_line);
  const std::vector<std::string>& all = reader.names();
  // The sensors the chain uses (--chain may name a part of them), in the input's order.
  std::vector<std::string> names = all;
  if (!o.chain.empty()) {
    const std::vector<std::string> order = splitFields(o.chain, ',');
    chainFromNames(order, order, "--chain");  // names, repeats, at least two
    for (const std::string& n : order) {
      if (std::find(all.begin(), all.end(), n) == all.end()) {
        throw InputError("--chain", 0, 0, "unknown sensor '" + n + "' (the input has " + joined(all) + ")");
      }
    }
    names.clear();
    for (const std::string& n : all) {
      if (std::find(order.begin(), order.end(), n) != order.end()) names.push_back(n);
    }
  }
  const ChainSpec spec = !o.tree.empty()  ? readTreeFile(o.tree, names)
                         : o.chain.empty() ? chainFromNames(names, names, "the input's sensor order")
                                           : parseChain(o.chain, names, "--chain");
  std::vector<std::size_t> use;  // the input's sensor of each of `names`
  for (const std::string& n : names) {
    use.push_back(static_cast<std::size_t>(std::find(all.begin(), all.end(), n) - all.begin()));
  }
  const ChainOptions co = chainOptions(o);
  const EulerSequence seq = EulerSequence::parse(o.euler);
  spdlog::info("{}: a chain stream of {} sensors; joints {}; calibrated on the first {} s",
               name, names.size(), spec.jointList(names), shortNumber(co.calib_s));
  std::vector<std::string> joint_names;
  for (const auto& l : spec.joints) joint_names.push_back(ChainSpec::jointName(names, l));
  std::string text = "t";
  std::string one = anglesCsvHeader(seq, true);
  one.pop_back();  // '\n'
  const std::vector<std::string> cols = splitFields(one, ',');
  for (const std::string& j : joint_names) {
    for (std::size_t c = 1; c < cols.size(); ++c) text += "," + j + "_" + cols[c];
  }
  text += '\n';
  auto write = [&]() {
    std::fwrite(text.data(), 1, text.size(), stdout);
    std::fflush(stdout);
    text.clear();
  };
  write();
  ChainStreamFilter stream(names, spec, co, name);
  std::vector<ChainStreamRow> rows;
  std::string row;
  auto hand_on = [&]() {
    for (const ChainStreamRow& r : rows) {
      appendNumber(text, r.t, 12);
      for (std::size_t j = 0; j < spec.joints.size(); ++j) {
        row.clear();
        appendAnglesCsvRow(row, r.t, r.q_rel[j], seq, &r.sigma_rad[j]);
        text.append(row, row.find(','), row.size() - row.find(',') - 1);  // without t and '\n'
      }
      text += '\n';
    }
    rows.clear();
    write();
  };
  double t = 0.0;
  long line = 0;
  std::vector<Vec3> acc, gyr, a(names.size()), g(names.size());
  try {
    while (reader.next(t, acc, gyr, line)) {
      for (std::size_t i = 0; i < use.size(); ++i) {
        a[i] = acc[use[i]];
        g[i] = gyr[use[i]];
      }
      stream.push(t, a, g, line, rows);
      if (!rows.empty()) hand_on();
    }
  } catch (const InputError&) {
    // Everything before the bad row, then the error ends the stream.
    if (stream.started()) stream.finish(rows);
    hand_on();
    throw;
  } catch (const EstimationError&) {
    hand_on();  // the rows before a diverged one
    throw;
  }
  try {
    stream.finish(rows);
  } catch (const EstimationError&) {
    hand_on();
    throw;
  }
  hand_on();
  for (std::size_t j = 0; j < joint_names.size(); ++j) {
    const auto& rt = stream.result().joints[j].relock_times;
    if (!rt.empty()) spdlog::warn("{}: joint {} re-locked {} times", name, joint_names[j], rt.size());
  }
  return 0;
}

/// smooth|filter CHAIN.csv: N sensors on a chain or tree of segments, one
/// smoother or one filter over all of them.
int runChain(const EstimateOpts& o) {
  const bool filter = o.p.method == "filter";
  refuseForChain(o, {{"--markdown", !o.markdown.empty() && o.ref.empty(), "needs --ref (the joints' scores)"},
                     {"-o -", o.out == "-", "is for two sensors, not a chain trial"}});
  checkAnatomicalFlags(o, true);
  if (o.anatomical) parseCalibPose(o.calib_pose);  // before anything is read
  if (!o.imus.empty() && !o.in.path.empty()) {
    throw InputError("--imu", 0, 0, "give a chain TRIAL or its sensors' files (--imu NAME=FILE), not both");
  }
  if (o.imus.empty() && (o.in.path.empty() || o.in.path == "-")) {
    throw InputError("TRIAL", 0, 0,
                     o.online ? "--online streams two sensors from standard input; a chain is read "
                                "from its file (filter --online CHAIN.csv calibrates on the first "
                                "--calib-seconds, default 20, as a live run would)"
                              : "no chain trial given");
  }
  if (!o.chain.empty() && !o.tree.empty()) {
    throw InputError("--tree", 0, 0, "give --chain or --tree, not both");
  }
  using Clock = std::chrono::steady_clock;
  const auto t_read = Clock::now();
  ChainTrial trial;
  std::optional<ChainSpec> given_spec;
  Json pairing;
  std::vector<std::string> inputs;  // not to be overwritten
  if (o.imus.empty()) {
    inputs.push_back(o.in.path);
    trial = readChainCsv(o.in.path, o.in.readOptions());
  } else {
    std::vector<std::string> names;
    for (const std::string& a : o.imus) {
      const auto eq = a.find('=');
      const std::string name = a.substr(0, eq == std::string::npos ? 0 : eq);
      if (eq == std::string::npos || name.empty() || eq + 1 == a.size()) {
        throw InputError("--imu", 0, 0, "expected NAME=FILE (a sensor name without spaces, commas or '='), got '" + a + "'");
      }
      if (const std::string why = sensorNameProblem(name); !why.empty()) {
        throw InputError("--imu", 0, 0, why);
      }
      if (std::find(names.begin(), names.end(), name) != names.end()) {
        throw InputError("--imu", 0, 0, "sensor '" + name + "' is given twice");
      }
      names.push_back(name);
      inputs.push_back(a.substr(eq + 1));
    }
    if (names.size() < 2) throw InputError("--imu", 0, 0, "a chain needs at least two sensors (--imu NAME=FILE each)");
    checkDistinctInputs(inputs, "--imu");
    checkChainPairOptions(o.in.pair);  // before any file is read
    given_spec = !o.tree.empty()   ? readTreeFile(o.tree, names)
                 : o.chain.empty() ? parseChain(joined(names), names, "the --imu order")
                                   : parseChain(o.chain, names, "--chain");
    std::vector<SingleImu> imus;
    const TrialReadOptions read = o.in.readOptions();
    for (std::size_t i = 0; i < inputs.size(); ++i) {
      imus.push_back(readImuFile(inputs[i], read));
      const SingleImu& s = imus.back();
      spdlog::info("{}: {} ({}), {} samples at {:.4g} Hz (time from {})", s.source, names[i],
                   formatName(s.format), s.size(), s.rate_hz, s.time_source);
    }
    ChainPairResult pr = pairChainRecordings(imus, names, *given_spec, o.in.pair);
    for (const auto& w : pr.warnings) spdlog::warn("{}", w);
    for (std::size_t i = 0; i < names.size(); ++i) {
      spdlog::info("{}: clock offset {:.4f} s, {} samples interpolated", names[i],
                   pr.clock_offsets_s[i], pr.interpolated[i]);
    }
    if (pr.trials.size() != 1) {
      throw InputError(inputs.front(), 0, 0,
                       "the recordings split into pieces at long dropouts; cut them at the gaps "
                       "first (a chain trial is one piece)");
    }
    pairing = chainPairJson(pr, names, inputs);
    trial = std::move(pr.trials.front());
  }
  const double read_s = std::chrono::duration<double>(Clock::now() - t_read).count();
  const std::size_t in_file = trial.sensors();
  const ChainSpec spec =
      given_spec        ? *given_spec
      : !o.tree.empty() ? readTreeFile(o.tree, trial.names)
      : o.chain.empty() ? chainOf(trial, {}, "the trial's sensor order")
                        : chainOf(trial, splitFields(o.chain, ','), "--chain");
  if (trial.sensors() < in_file) {
    spdlog::info("{}: --chain uses {} of the trial's {} sensors", trial.source, trial.sensors(), in_file);
  }
  const std::vector<ChainKnee> knees = o.anatomical ? chainKnees(o, trial.names, spec) : std::vector<ChainKnee>{};
  // The reference before the solve: one that cannot score any joint costs no run.
  std::optional<ChainReference> ref;
  if (!o.ref.empty()) {
    ref = readChainReferenceCsv(o.ref);
    std::vector<std::pair<std::string, std::string>> pairs;
    for (const auto& l : spec.joints) pairs.emplace_back(trial.names[l.parent], trial.names[l.child]);
    const std::vector<char> ok = scorableJoints(*ref, pairs);
    for (std::size_t j = 0; j < ok.size(); ++j) {
      if (!ok[j]) {
        const std::string& lacking = ref->find(pairs[j].first) == ref->names.size() ? pairs[j].first : pairs[j].second;
        spdlog::warn("{}: no reference body for sensor {} (columns {}_q_w..z): joint {}-{} is not scored",
                     o.ref, lacking, lacking, pairs[j].first, pairs[j].second);
      }
    }
  }
  const std::string prefix = chainPrefix(o, inputs);
  std::vector<std::pair<std::string, std::string>> outs = {{"--report", o.report},
                                                           {"-o", prefix + "_orientations.csv"}};
  if (o.format == "opensim") {
    chainOpenSimNames(trial.names, knees);  // the names checked before the solve
    outs.push_back({"--format opensim", prefix + "_orientations.sto"});
    if (!knees.empty()) {
      outs.push_back({"--format opensim", prefix + ".mot"});
      const OpenSensePaths os = openSensePaths(prefix + ".mot");
      for (const std::string* f : {&os.calibration, &os.placer, &os.ik}) outs.push_back({"--format opensim", *f});
    }
  }
  for (const auto& l : spec.joints) outs.push_back({"-o", prefix + "_" + ChainSpec::jointName(trial.names, l) + ".csv"});
  if (!o.markdown.empty()) outs.push_back({"--markdown", o.markdown});
  std::vector<std::string> not_outputs = inputs;
  not_outputs.push_back(o.tree);
  not_outputs.push_back(o.ref);
  checkOutputs(outs, not_outputs);
  checkReplacesAReport(o);
  spdlog::info("{}: {} sensors, {} samples at {} Hz; joints {}", trial.source, trial.sensors(),
               trial.size(), trial.rate_hz, spec.jointList(trial.names));
  const ChainOptions co = chainOptions(o);
  const EulerSequence seq = EulerSequence::parse(o.euler);
  const auto t_solve = Clock::now();
  const ChainAngles res =
      filter ? filterChain(trial, spec, co, seq, knees) : smoothChain(trial, spec, co, seq, knees);
  const double solve_s = std::chrono::duration<double>(Clock::now() - t_solve).count();
  // Scored before anything is written: a reference that does not fit leaves no angles behind.
  std::vector<std::optional<Evaluation>> evaluations;
  if (ref) evaluations = evaluateChain(res, *ref, &trial, o.eval);

  const auto t_write = Clock::now();
  std::vector<std::pair<std::string, std::string>> files;  // made first, then written
  for (const auto& j : res.joints) {
    AnglesTable table;
    table.t = trial.t;
    table.q_S1S2 = j.q;
    table.sigma_rad = j.sigma_rad;
    table.euler = seq;
    if (j.anatomical) {
      table.anatomical_deg = j.anatomical->angles_deg;
      table.anatomical_sigma_deg = j.anatomical->sigma_deg;
    }
    files.emplace_back(prefix + "_" + j.name + ".csv", formatAnglesCsv(table));
  }
  files.emplace_back(prefix + "_orientations.csv",
                     formatQuaternionTable(trial.t, trial.names, res.q_GS, 10));
  Json opensim;
  if (o.format == "opensim") opensim = chainOpenSimFiles(trial, res, knees, prefix, files);
  for (const auto& [path, text] : files) writeFileAtomically(path, text);
  Json plots;
  if (!o.plot.empty()) {
    // One figure per joint: its Euler angles (and a knee's anatomical ones).
    for (const auto& j : res.joints) {
      const std::string csv = prefix + "_" + j.name + ".csv";
      const std::string name = std::filesystem::path(csv).stem().string();
      plotFile(o.plot, csv, name);
      plots.push_back((std::filesystem::path(o.plot) / (name + ".png")).string());
    }
  }
  Json report = res.report;
  std::string markdown;
  for (std::size_t j = 0; j < evaluations.size(); ++j) {
    if (!evaluations[j]) continue;
    const Evaluation& e = *evaluations[j];
    const std::string& name = res.joints[j].name;
    Json v = evaluationReport(e, seq, o.ref, " (joint " + name + ")", true);
    const std::string stem = std::filesystem::path(prefix + "_" + name + ".csv").stem().string();
    if (!o.plot.empty()) v["plots"] = plotEvaluation(e, seq, o.plot, stem);
    report["joints"][j]["evaluation"] = v;
    markdown += (markdown.empty() ? "" : "\n") + evaluationMarkdown(e, seq, stem + " against " + o.ref);
  }
  if (!o.markdown.empty()) writeFileAtomically(o.markdown, markdown);
  const double write_s = std::chrono::duration<double>(Clock::now() - t_write).count();
  if (!plots.is_null()) report["plots"] = plots;
  if (o.gait) {
    // Each knee's gait cycles, as for two sensors (heel strikes on its shank sensor).
    for (std::size_t j = 0; j < res.joints.size(); ++j) {
      const ChainJointAngles& ja = res.joints[j];
      if (!ja.anatomical) continue;
      std::string warning;
      const ChainLink& l = spec.joints[j];
      report["joints"][j]["gait"] = gaitReport(trial.pair(l.parent, l.child), ja.anatomical->angles_deg, &warning);
      if (!warning.empty()) spdlog::warn("{}: knee {}: {}", trial.source, ja.name, warning);
    }
  }
  report["time_s"]["read"] = read_s;
  report["time_s"]["write"] = write_s;
  report["time_s"]["total"] = read_s + solve_s + write_s;
  Json written = Json::array();
  for (const auto& f : files) written.push_back(f.first);
  report["outputs"] = written;
  if (!pairing.is_null()) report["pairing"] = pairing;
  if (!opensim.is_null()) report["opensim"] = opensim;
  if (!o.report.empty()) writeFileAtomically(o.report, json::dump(report, 2) + "\n");
  spdlog::info("{}: {} sensors, {} joints, {} samples in {:.3f} s -> {}_*.csv", o.p.method, trial.sensors(),
               spec.joints.size(), trial.size(), json::numberOr(report.at("time_s"), "total"), prefix);
  return 0;
}

int runEstimate(const EstimateOpts& o) {
  std::optional<std::pair<std::vector<std::string>, long>> stdin_header;
  if (o.online && o.imus.empty() && o.in.imu1.empty() && o.in.imu2.empty() &&
      (o.in.path.empty() || o.in.path == "-")) {
    // Standard input: its header says whether a chain or two sensors stream.
    if (o.anatomical) checkAnatomicalFlags(o, false);  // before waiting for input
    long line = 0;
    std::vector<std::string> header = readHeaderFields(std::cin, line, "<stdin>");
    if (header.empty()) throw InputError("<stdin>", 0, 0, "empty input: no header");
    if (isChainHeader(header)) {
      checkAnatomicalFlags(o, true);
      return runChainStream(o, std::move(header), line);
    }
    if (!o.chain.empty() || !o.tree.empty()) {
      throw InputError(o.chain.empty() ? "--tree" : "--chain", 0, 0,
                       "standard input holds a two-sensor trial (acc1_x ...), not a chain's");
    }
    stdin_header.emplace(std::move(header), line);
  } else if (!o.chain.empty() || !o.tree.empty() || !o.imus.empty() ||
             (!o.in.path.empty() && isChainCsv(o.in.path))) {
    return runChain(o);
  }
  checkEstimateOptions(o);
  // --side, --calib-pose, --knee-calibration: read and checked once, before the trial.
  const std::optional<KneeCalibrationOptions> knee =
      o.anatomical ? std::optional<KneeCalibrationOptions>(kneeOptions(o, o.side)) : std::nullopt;
  const PipelineOptions p = pipelineOptions(o);
  if (o.online) {
    if (!stdin_header) {
      throw InputError(o.in.path.empty() ? "--online" : o.in.path, 0, 0,
                       "--online reads standard input; give no TRIAL (or '-')");
    }
    return runOnline(o, p, std::move(stdin_header->first), stdin_header->second);
  }
  if (o.in.path.empty() && o.in.imu1.empty()) {
    throw InputError("TRIAL", 0, 0, "no trial given (TRIAL, --imu1/--imu2, or --online)");
  }
  using Clock = std::chrono::steady_clock;
  const auto t_read = Clock::now();
  TrialCheck check;
  Json pairing;
  const ImuTrial trial = o.in.load(&check, &pairing);
  const double read_s = std::chrono::duration<double>(Clock::now() - t_read).count();
  const EulerSequence seq = EulerSequence::parse(o.euler);
  checkStillStart(o.in.static_seconds, trial);
  if (knee) poseSamples(trial, *knee);  // a --calib-pose outside the trial
  PipelineResult res;
  try {
    res = estimateJointAngles(trial, check, p);
  } catch (const EstimationError&) {
    rethrowWithClockDriftHint(trial);
  }
  res.times.read = read_s;

  const auto t_write = Clock::now();
  AnglesTable table;
  table.t = trial.t;
  table.q_S1S2 = res.relative();
  table.euler = seq;
  table.sigma_rad = res.sigma_rel;
  const std::string out = outputPath(o);
  Json anatomical, gait;
  std::optional<KneeCalibration> kcal;
  if (knee) {
    const AnatomicalAngles an = anatomicalAngles(trial, res, *knee);
    table.anatomical_deg = an.angles_deg;
    table.anatomical_sigma_deg = an.sigma_deg;
    anatomical = kneeCalibrationJson(an.calibration);
    const KneeCalibration& kc = an.calibration;
    kcal = kc;
    spdlog::info("knee ({}): flexion axis j1 = [{:.3f}, {:.3f}, {:.3f}] in S1 (spread {:.1f} deg, "
                 "halves {:.2f} deg apart); pose {:.2f}-{:.2f} s ({})",
                 sideName(kc.side), kc.j1.x(), kc.j1.y(), kc.j1.z(), kc.axis_spread_deg,
                 kc.axis_split_half_deg, kc.pose_begin_s, kc.pose_end_s, kc.pose_source);
    if (o.gait) {
      std::string warning;
      gait = gaitReport(trial, an.angles_deg, &warning);
      if (!warning.empty()) {
        spdlog::warn("{}: {}", trial.source, warning);
      } else {
        spdlog::info("gait: {} cycles ({}), cadence {:.1f} steps/min, flexion range {:.1f} +- {:.1f} deg",
                     json::numberOr(gait, "cycles"), gait.at("boundary").get<std::string>(),
                     json::numberOr(gait, "cadence_steps_per_min"),
                     json::numberOr(gait.at("range_of_motion_deg").at("flexion"), "mean"),
                     json::numberOr(gait.at("range_of_motion_deg").at("flexion"), "sd"));
      }
    }
  }
  // The evaluation first: a reference that does not fit leaves no angles behind.
  Json evaluation;
  if (!o.ref.empty()) {
    evaluation = runEvaluation(table, readReferenceCsv(o.ref), o.ref, o.eval, o.plot,
                               std::filesystem::path(out).stem().string(), o.markdown, &trial);
  }
  Json opensim;
  if (o.format == "opensim") opensim = writeOpenSim(trial, res, table, *kcal, motPath(o));
  writeAnglesCsv(out, table);
  res.times.write = std::chrono::duration<double>(Clock::now() - t_write).count();
  Json report = pipelineReport(trial, check, p, res);
  if (!pairing.is_null()) report["pairing"] = pairing;
  if (!o.ref.empty()) report["evaluation"] = evaluation;
  if (!anatomical.is_null()) report["anatomical"] = anatomical;
  if (!gait.is_null()) report["gait"] = gait;
  if (!opensim.is_null()) report["opensim"] = opensim;
  if (!o.report.empty()) writeFileAtomically(o.report, json::dump(report, 2) + "\n");
  const double total = res.times.read + res.times.preprocess + res.times.joint_center +
                       res.times.initialise + res.times.solve + res.times.write;
  spdlog::info("{}: {} samples in {:.3f} s -> {}", p.method, trial.size(), total,
               out == "-" ? "stdout" : out);
  return 0;
}

/// A non-negative option whose default differs for chain trials: sets
/// `value` and records that it was given.
void addGivenOption(CLI::App* cmd, const std::string& name, double& value, bool& given,
                    const std::string& help) {
  cmd->add_option_function<double>(
         name,
         [&value, &given](double v) {
           value = v;
           given = true;
         },
         help)
      ->check(kNonNegative);
}

CLI::App* addEstimateCommand(CLI::App& app, const std::string& method, const std::string& help,
                             std::shared_ptr<EstimateOpts> o) {
  auto* cmd = app.add_subcommand(method, help);
  o->p.method = method;
  o->in.addOptions(cmd, method != "filter");
  cmd->add_option("-o,--output", o->out,
                  "Angles CSV to write ('-' = stdout; default TRIAL_" + method + ".csv)");
  cmd->add_option("--report", o->report, "Report JSON to write (solver summary, timings, r)");
  cmd->add_flag("--force", o->force,
                "Let --report replace an existing file that is not a smooth/filter report");
  cmd->add_option("--r1", o->r1, "Joint-centre vector of sensor 1, x,y,z [m] (default: estimated)")
      ->delimiter(',')
      ->expected(3);
  cmd->add_option("--r2", o->r2, "Joint-centre vector of sensor 2, x,y,z [m] (default: estimated)")
      ->delimiter(',')
      ->expected(3);
  cmd->add_option("--acc-bias1", o->b1,
                  "Accelerometer bias of sensor 1, x,y,z [m/s^2], held fixed (default: estimated)")
      ->delimiter(',')
      ->expected(3);
  cmd->add_option("--acc-bias2", o->b2,
                  "Accelerometer bias of sensor 2, x,y,z [m/s^2], held fixed (default: estimated)")
      ->delimiter(',')
      ->expected(3);
  cmd->add_option("--euler", o->euler, "Euler sequence of the angle columns (intrinsic)")
      ->capture_default_str();
  cmd->add_option("--ref", o->ref,
                  "Reference CSV to score against (metrics in the log and the --report JSON); "
                  "a chain's has one body per sensor (NAME_q_w..z) and scores every joint");
  addEvaluationOptions(cmd, o->eval);
  cmd->add_option("--plot", o->plot,
                  "With --ref: folder for PNG plots (share/jointkin/plot.py, matplotlib); a chain "
                  "trial: one plot of each joint's angles");
  cmd->add_option("--markdown", o->markdown, "With --ref: the metrics as a Markdown report");
  cmd->add_flag("--anatomical", o->anatomical,
                "Also the knee's anatomical angles (Grood & Suntay / ISB): flexion_deg, "
                "adduction_deg, rotation_deg, from a functional calibration (needs --side; a "
                "chain trial: each knee's, the side from --side or the sensor names' _l/_r)");
  cmd->add_option("--side", o->side, "With --anatomical: left or right knee (signs mirrored)")
      ->check(CLI::IsMember({"left", "right"}));
  cmd->add_option("--calib-pose", o->calib_pose,
                  "With --anatomical: START:END [s] of an upright standing pose (default: the "
                  "still start)");
  cmd->add_flag("--any-pose", o->any_pose,
                "With --anatomical: the pose need not be an upright stand (a mechanism, a robot, "
                "an elbow held otherwise): zero is that pose");
  cmd->add_option("--knee-calibration", o->knee_calibration,
                  "With --anatomical: use the knee calibration of this report (smooth/filter "
                  "--anatomical --report of a calibration trial, sensors not moved since) "
                  "instead of calibrating on this trial");
  cmd->add_flag("--gait", o->gait,
                "With --anatomical: gait cycles (heel strikes on the shank sensor) in the report");
  cmd->add_option("--format", o->format,
                  "csv (angles CSV) or opensim (with --anatomical: NAME.mot of the knee "
                  "angles and NAME_orientations.sto for OpenSense; a chain trial: also "
                  "PREFIX_orientations.sto of every sensor, with --anatomical PREFIX.mot)")
      ->capture_default_str()
      ->check(CLI::IsMember({"csv", "opensim"}));
  addJointCenterOptions(cmd, o->p.joint_center);
  addDerivativeOptions(cmd, o->p.derivative);
  if (method == "filter") {
    cmd->add_option("--link-sigma", o->p.filter.link_sigma, "Link noise std [m/s^2]")
        ->capture_default_str()
        ->check(kPositive);
    cmd->add_option("--lost-lock-nis", o->p.filter.lost_lock_nis,
                    "Lost-lock monitor: re-lock where the link's normalised innovation squared, "
                    "averaged over 2 s, exceeds this (3 when consistent; docs/algorithms.md); 0: "
                    "no monitor")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
  } else {
    cmd->add_option("--filter-link-sigma", o->p.filter.link_sigma,
                    "Link noise std of the filter that gives the start [m/s^2]")
        ->capture_default_str()
        ->check(kPositive);
  }
  cmd->add_option("--chain", o->chain,
                  "A chain trial (acc_NAME_x ... gyr_NAME_z per sensor): the sensors from the root "
                  "down, NAME,NAME,... (default: the file's order); writes PREFIX_PARENT-CHILD.csv "
                  "per joint and PREFIX_orientations.csv (PREFIX from -o, default TRIAL_" + method + ")");
  cmd->add_option("--tree", o->tree,
                  "A chain trial's joints as a tree: a text file of 'parent child' lines (both legs "
                  "from the pelvis)");
  cmd->add_option("--knee", o->knees,
                  "With --anatomical on a chain trial: a joint PARENT-CHILD to give knee angles "
                  "(repeat per knee; default: every thigh*-shank* joint; the side from --side or "
                  "the names' _l/_r)");
  cmd->add_option("--imu", o->imus,
                  "Instead of a chain TRIAL: one sensor's own file, NAME=FILE (repeat per sensor; "
                  "any per-sensor format of --imu1); the files are paired as --imu1/--imu2 are, "
                  "each child's clock offset against its parent's; the chain is the --imu order "
                  "unless --chain/--tree say otherwise");
  SmootherOptions& so = o->p.smoother;
  cmd->add_option_function<std::string>(
         "--calibrate",
         [&so, o](const std::string& v) {
           if (v != "pairs") setCalibrationMode(so, v);  // pairs: a chain's (ChainOptions)
           o->calibrate = v;
         },
         method == "filter"
             ? "Refine the joint-centre fit's calibration by the smoother's calibration solve "
               "before filtering (a chain trial: the chain smoother's, then no --refits): rb "
               "(offline the default: r and the accelerometer biases), r, b; none keeps the "
               "fit's; pairs (a chain trial) is rb here. Two sensors with --online or "
               "--calib-seconds: the fit's is kept unless this is given (then solved on the "
               "calibration seconds)"
             : "Estimate with the orientations (one Ceres block, 3-D link, 1-sigma in the "
               "report): rb (the default: r and the accelerometer biases), r, b; none keeps the "
               "joint-centre fit's. A chain trial: pairs (its default: each joint by its own "
               "two-sensor calibration solve, then the chain with them held), or rb, r, b, none "
               "in the chain's own solve")
      ->check(CLI::IsMember({"r", "b", "rb", "none", "pairs"}));
  cmd->add_option("--align-window", o->p.align_window_s,
                  "Seconds of motion used for the initial relative heading")
      ->capture_default_str()
      ->check(kPositive);
  cmd->add_flag("--as-delivered", o->as_delivered,
                "Estimate from channels found resampled from a lower native rate as they are "
                "(default: interpolated again from their native samples by a cubic spline; "
                "docs/algorithms.md)");
  cmd->add_flag("--resampling-kernel", o->p.equalize_bands,
                "Give an accelerometer found resampled and used as delivered (--as-delivered, or "
                "its native samples not told apart) its kernel on the angular acceleration too "
                "(docs/algorithms.md)");
  cmd->add_option("--acc-lag", o->acc_lag_ms,
                  "Each accelerometer's lag behind its own gyro [ms]: one value for both sensors "
                  "or two (sensor 1, sensor 2), applied as given; without it the smoother "
                  "estimates and compensates it (docs/algorithms.md); 0 switches that off. "
                  "Two-sensor trials offline (refused for chains and --online)")
      ->delimiter(',')
      ->expected(1, 2)
      ->check(rangeWithoutNan(-100.0, 100.0));
  cmd->add_option("--max-heading-sigma", o->p.max_heading_sigma_deg,
                  "Refuse a joint whose relative heading (rotation about the vertical) the "
                  "estimate leaves this uncertain [deg, 1-sigma from the link's cost profile; "
                  "warned above 5]: its centre stays put or moves only up and down "
                  "(docs/algorithms.md); 0: no check. Offline runs only")
      ->capture_default_str()
      ->check(kNonNegative);
  cmd->add_option("--min-heading-excitation", o->p.min_heading_excitation,
                  "Also refuse before the solve when neither sensor shows this much slow "
                  "horizontal acceleration (a screen, a fraction of its noise; "
                  "docs/algorithms.md); 0: no screen. Offline runs only")
      ->capture_default_str()
      ->check(kNonNegative);
  return cmd;
}

}  // namespace

Runner addSmoothCommand(CLI::App& app) {
  auto o = std::make_shared<EstimateOpts>();
  auto* cmd = addEstimateCommand(
      app, "smooth",
      "Joint angles by optimisation-based smoothing over all samples (Opt.-algorithm 2, Ceres)", o);
  SmootherOptions& s = o->p.smoother;
  cmd->add_option("--link-sigma", s.link_sigma,
                  "Link noise std [m/s^2]; 0 = from the residuals at the start point")
      ->capture_default_str()
      ->check(kNonNegative);
  cmd->add_option("--loss", s.loss, "Robust loss on the link: huber | cauchy | none")
      ->capture_default_str()
      ->check(CLI::IsMember({"huber", "cauchy", "none"}));
  cmd->add_option("--loss-scale", s.loss_scale, "Robust loss scale, in link sigmas")
      ->capture_default_str()
      ->check(kPositive);
  cmd->add_option("--bias-segment", s.bias_segment_s,
                  "Gyro-bias correction: segment length [s]; 0 = keep the still-start bias")
      ->capture_default_str()
      ->check(kNonNegative);
  cmd->add_option("--bias-rw", s.bias_random_walk,
                  "Gyro-bias random walk between segments [rad/s/sqrt(s)]")
      ->capture_default_str()
      ->check(kPositive);
  addGivenOption(cmd, "--window", s.window_s, o->window_given,
                 "Trials longer than this (+ margins) are smoothed in windows [s]; 0 = never "
                 "(default 600; a chain's 240)");
  cmd->add_option("--margin", s.margin_s, "Data on each side of a window [s]")
      ->capture_default_str()
      ->check(kPositive);
  cmd->add_option("--max-iterations", s.max_iterations, "Gauss-Newton/LM iterations at most")
      ->capture_default_str()
      ->check(kPositive);
  addGivenOption(cmd, "--max-rate", s.max_rate_hz, o->max_rate_given,
                 "Trials sampled faster are smoothed at every m-th sample (the smallest m that "
                 "brings the rate to this or below), interpolated along the gyro [Hz]; 0 = never "
                 "(default 200; a chain's 100)");
  addGivenOption(cmd, "--calib-rate", s.calibration_rate_hz, o->calib_rate_given,
                 "Rate of the smoother that estimates r and the accelerometer biases (then held "
                 "at the full rate) [Hz]; 0 = the trial's rate (default 50; a chain's own "
                 "solve, --calibrate rb/r/b, 25)");
  cmd->add_flag("!--no-full-rate", s.refine_full_rate,
                "Skip the full-rate pass after the calibration: the reduced-rate solution, "
                "interpolated along the gyro, is the answer");
  cmd->add_option("--threads", s.threads, "Threads for Ceres; 0 = all cores")
      ->capture_default_str();
  cmd->add_option("--sparse", s.sparse_library,
                  "Sparse Cholesky: auto (Eigen for the calibration solve of four or more "
                  "sensors, SuiteSparse otherwise) | suitesparse | cxsparse | eigen")
      ->capture_default_str()
      ->check(CLI::IsMember({"auto", "suitesparse", "cxsparse", "eigen"}));
  cmd->add_flag("!--no-banded", s.banded_ordering,
                "Let the sparse library choose the elimination order instead of time order");
  return [o]() { return runEstimate(*o); };
}

Runner addFilterCommand(CLI::App& app) {
  auto o = std::make_shared<EstimateOpts>();
  auto* cmd = addEstimateCommand(
      app, "filter",
      "Joint angles by the multiplicative EKF over both sensors' orientations (Filt.-algorithm 1; "
      "a chain trial: over all its sensors); causal: the same angles offline and --online",
      o);
  cmd->add_flag("--online", o->online,
                "Read the trial CSV from standard input and write an angles row to standard "
                "output for every input row, flushed as it goes (2 samples behind); a chain "
                "trial on standard input gives one row of every joint's columns per sample; "
                "a chain TRIAL file is filtered causally into its files; both calibrated on "
                "the first --calib-seconds (default 20) as a live run would be");
  cmd->add_option("--calib-seconds", o->p.stream.calib_s,
                  "Seconds at the start that give the filter's start: without --r1/--r2 r and "
                  "the accelerometer biases (joint-centre fit) and the heading; with them the "
                  "heading (0 = the whole trial; --online: default 20)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 3600.0));
  cmd->add_option("--refits", o->chain_refits,
                  "A chain trial, offline with --calibrate none: at most this many passes of "
                  "'refit every joint's r with the filter's orientations, filter again' (until no "
                  "r moves by 0.2 mm); 0 = keep the joint-centre fits' r")
      ->capture_default_str()
      ->check(CLI::Range(0, 100));
  cmd->add_flag("!--no-bias", o->p.filter.estimate_bias,
                "Do not estimate gyro-bias corrections (keep the still-start bias)");
  cmd->add_option("--bias-rw", o->p.filter.bias_random_walk,
                  "Gyro-bias random walk of the filter's bias states [rad/s/sqrt(s)]")
      ->capture_default_str()
      ->check(kPositive);
  return [o]() { return runEstimate(*o); };
}

}  // namespace jointkin::cli
