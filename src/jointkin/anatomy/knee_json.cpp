// jointkin: the knee calibration's side and its JSON form (the report's
// `anatomical` object, docs/conventions.md), apart from the calibration's
// numerics so that the readers' fuzz target can take them alone.
#include <algorithm>
#include <cctype>
#include <cmath>

#include "jointkin/anatomy/knee.hpp"
#include "jointkin/error.hpp"

namespace jointkin {

Side parseSide(const std::string& name) {
  std::string s = name;
  for (auto& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (s == "right") return Side::Right;
  if (s == "left") return Side::Left;
  throw InputError::badSetting(Setting::Side, "unknown side '" + name + "' (use left or right)");
}

const char* sideName(Side side) { return side == Side::Left ? "left" : "right"; }

Json kneeCalibrationJson(const KneeCalibration& c) {
  Json v = Json::object();
  v["joint_coordinate_system"] =
      "Grood & Suntay 1983 (ISB): flexion about the femur's medio-lateral axis, adduction about "
      "the floating axis, internal rotation about the tibia's long axis; zero in the pose";
  v["side"] = sideName(c.side);
  v["j1"] = c.j1;
  v["j2"] = c.j2;
  v["q_S1F"] = json::quat(positiveW(c.q_S1F));
  v["q_S2T"] = json::quat(positiveW(c.q_S2T));
  auto axes = [](const Quat& q) {
    const Mat3 R = q.toRotationMatrix();
    Json a = Json::object();
    a["anterior"] = Vec3(R.col(0));
    a["left"] = Vec3(R.col(1));
    a["up"] = Vec3(R.col(2));
    return a;
  };
  v["femur_axes_in_S1"] = axes(c.q_S1F);
  v["tibia_axes_in_S2"] = axes(c.q_S2T);
  v["tibia_frame"] = c.tibia_frame;
  Json& p = v["pose"];
  p["source"] = c.pose_source;
  p["upright_required"] = c.upright_required;
  p["begin_s"] = c.pose_begin_s;
  p["end_s"] = c.pose_end_s;
  p["rate_rms_deg_s"] = c.pose_rate_deg_s;
  p["thigh_vector_deg"] = c.thigh_vector_deg;
  p["shank_vector_deg"] = c.shank_vector_deg;
  Json& a = v["flexion_axis"];
  a["method"] = "principal axis of the relative angular velocity in S1 (samples faster than the threshold)";
  a["principal_axis_S1"] = c.j1_principal;
  a["principal_axis_S2"] = c.j2_principal;
  a["samples"] = c.axis_samples;
  a["spread_deg"] = c.axis_spread_deg;
  a["split_half_deg"] = c.axis_split_half_deg;
  a["excitation_rms_deg_s"] = c.axis_excitation_deg_s;
  a["tilt_in_pose_deg"] = c.axis_tilt_deg;
  a["sign_rule"] = "flexion mostly positive: |95th percentile| >= |5th percentile|";
  v["warnings"] = c.warnings;
  return v;
}

KneeCalibration kneeCalibrationFromJson(const Json& root, const std::string& source) {
  const Json& v = root.is_object() && root.contains("anatomical") ? root.at("anatomical") : root;
  auto fail = [&](const std::string& why) -> void {
    throw InputError(source, 0, 0, "not a knee calibration: " + why +
                                       " (a report with the anatomical calibration, or its \"anatomical\" object)");
  };
  if (!v.is_object()) fail("no \"anatomical\" object");
  for (const char* key : {"side", "q_S1F", "q_S2T"}) {
    if (!v.contains(key)) fail(std::string("no \"") + key + "\"");
  }
  if (!v.at("side").is_string()) fail("\"side\" is not a string");
  KneeCalibration c;
  try {
    c.side = parseSide(v.at("side").get<std::string>());
    c.q_S1F = json::toQuat(v.at("q_S1F"), "q_S1F");
    c.q_S2T = json::toQuat(v.at("q_S2T"), "q_S2T");
  } catch (const InputError& e) {
    fail(e.message());
  }
  for (const Quat* q : {&c.q_S1F, &c.q_S2T}) {
    if (!q->coeffs().allFinite() || std::abs(q->norm() - 1.0) > 1e-6) fail("a quaternion is not of unit length");
  }
  c.q_S1F.normalize();
  c.q_S2T.normalize();
  c.j1 = c.j1_principal = c.q_S1F * Vec3::UnitY();
  c.j2 = c.j2_principal = c.q_S2T * Vec3::UnitY();
  c.pose_source = "given: " + source;
  c.tibia_frame = "given";
  if (v.contains("pose") && v.at("pose").is_object()) {
    c.pose_begin_s = json::numberOr(v.at("pose"), "begin_s");
    c.pose_end_s = json::numberOr(v.at("pose"), "end_s");
  }
  return c;
}

}  // namespace jointkin
