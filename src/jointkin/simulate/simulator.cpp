#include "jointkin/simulate/simulator.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

#include "jointkin/anatomy/knee.hpp"
#include "jointkin/error.hpp"
#include "jointkin/io/angles_csv.hpp"
#include "jointkin/io/output_file.hpp"
#include "jointkin/io/trial_csv.hpp"
#include "jointkin/simulate/motion.hpp"
#include "jointkin/io/trial_writer.hpp"

namespace jointkin::sim {

SensorGrade SensorGrade::named(const std::string& name) {
  SensorGrade g;
  if (name == "ideal") return g;
  if (name == "good") {
    g.gyr_noise = 0.003;
    g.acc_noise = 0.03;
    g.gyr_bias = 0.5 * kRadPerDeg;
    g.gyr_bias_rw = 2e-5;
    g.acc_bias = 0.02;
    g.gyr_bias_max = 1.0 * kRadPerDeg;
    g.acc_bias_max = 0.05;
    return g;
  }
  if (name == "consumer") {
    g.gyr_noise = 0.01;
    g.acc_noise = 0.08;
    g.gyr_bias = 1.5 * kRadPerDeg;
    g.gyr_bias_rw = 2e-4;
    g.acc_bias = 0.1;
    g.gyr_bias_max = 3.0 * kRadPerDeg;
    g.acc_bias_max = 0.3;
    return g;
  }
  throw InputError::badSetting(Setting::SensorGrade,
                                 "unknown sensor grade '" + name + "' (use ideal, good or consumer)");
}

namespace {

Quat randomRotation(std::mt19937_64& rng) {
  std::normal_distribution<double> N(0.0, 1.0);
  Quat q(N(rng), N(rng), N(rng), N(rng));
  return positiveW(q.normalized());
}

Quat randomRotationOfAngle(std::mt19937_64& rng, double angle_rad) {
  std::normal_distribution<double> N(0.0, 1.0);
  const Vec3 axis = Vec3(N(rng), N(rng), N(rng)).normalized();
  return quatExp(angle_rad * axis);
}

Vec3 randomSigns(std::mt19937_64& rng, double magnitude) {
  std::bernoulli_distribution B(0.5);
  return Vec3(B(rng) ? magnitude : -magnitude, B(rng) ? magnitude : -magnitude,
              B(rng) ? magnitude : -magnitude);
}

/// The sidecar's opening keys: what was simulated, how long, how fast.
Json simulationJson(const SimulationOptions& o, std::size_t samples, const char* source) {
  Json m = Json::object();
  m["source"] = source;
  m["version"] = JOINTKIN_VERSION;
  m["motion"] = o.motion;
  m["seed"] = static_cast<double>(o.seed);
  m["rate_hz"] = o.rate_hz;
  m["samples"] = samples;
  m["duration_s"] = static_cast<double>(samples) / o.rate_hz;
  m["static_s"] = o.static_s;
  m["speed"] = o.speed;
  m["vary"] = o.vary;
  return m;
}

/// The grade's error levels (nominal; with vary the biases are drawn up to its maxima).
Json sensorErrorsJson(const SimulationOptions& o) {
  Json s = Json::object();
  s["grade"] = o.grade_name;
  s["gyr_noise_rad_s"] = o.grade.gyr_noise;
  s["acc_noise_m_s2"] = o.grade.acc_noise;
  s["gyr_bias_rad_s"] = o.grade.gyr_bias;
  s["gyr_bias_rw_rad_s_sqrt_s"] = o.grade.gyr_bias_rw;
  s["acc_bias_m_s2"] = o.grade.acc_bias;
  return s;
}

/// The options checked and the motion they name.
std::unique_ptr<Motion> checkedMotion(const SimulationOptions& o) {
  if (!(o.rate_hz > 0.0)) throw InputError::badSetting(Setting::Rate, "rate must be positive");
  if (!(o.duration_s > 0.0)) throw InputError::badSetting(Setting::Duration, "duration must be positive");
  if (o.static_s < 0.0 || o.static_s >= o.duration_s) {
    throw InputError::badSetting(Setting::StaticSeconds, "still start must be in [0, duration)");
  }
  for (const auto& [name, f] : {std::pair{"acc_native_hz", o.acc_native_hz},
                                 std::pair{"gyr_native_hz", o.gyr_native_hz}}) {
    if (!(f == 0.0 || (f >= 1.0 && f <= 1e5))) {
      throw InputError(name, 0, 0, "a channel's native rate must be 0 (the trial's) or 1 Hz to 100 kHz");
    }
  }
  if (o.interp != "linear" && o.interp != "hold") {
    throw InputError("interp", 0, 0, "unknown interpolation '" + o.interp + "' (use linear or hold)");
  }
  for (const double lag : {o.acc_lag1_s, o.acc_lag2_s}) {
    if (!(std::abs(lag) <= 0.1)) throw InputError("acc_lag", 0, 0, "must be within +-0.1 s");
  }
  if (!(o.jitter_s >= 0.0 && o.jitter_s <= 0.01)) {
    throw InputError("jitter", 0, 0, "must be 0 to 0.01 s");
  }
  MotionParams mp;
  mp.duration_s = o.duration_s;
  mp.static_s = o.static_s;
  mp.speed = o.speed;
  mp.dof = o.dof;
  mp.seed = o.seed;
  mp.vary = o.vary;
  auto motion = makeMotion(o.motion, mp);
  return motion;
}

}  // namespace

Simulation simulate(const SimulationOptions& o) {
  const auto motion = checkedMotion(o);

  std::mt19937_64 rng(o.seed);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  std::normal_distribution<double> N(0.0, 1.0);

  Simulation sim;
  sim.options = o;
  // Random mounting of each sensor on its segment, and its position.
  const Mat3 R_seg1_S1 = randomRotation(rng).toRotationMatrix();
  const Mat3 R_seg2_S2 = randomRotation(rng).toRotationMatrix();
  const Vec3 jitter1(0.02 * U(rng), 0.02 * U(rng), 0.03 * U(rng));
  const Vec3 jitter2(0.02 * U(rng), 0.02 * U(rng), 0.03 * U(rng));
  Vec3 c1 = motion->sensor1_from_jc_seg1 + jitter1;  // sensor position rel. jc, seg frame
  Vec3 c2 = motion->sensor2_from_jc_seg2 + jitter2;
  std::uniform_real_distribution<double> Ur(0.05, 0.30);
  if (o.vary) {
    // |r| from 5 to 30 cm: the same direction, a drawn length (at least
    // 4 cm along the segment, so the sensor stays on it).
    for (Vec3* c : {&c1, &c2}) {
      const double len = Ur(rng);
      *c = len * c->normalized();
      if (std::abs(c->z()) < 0.04) c->z() = std::copysign(0.04, c->z());
    }
  }
  sim.r1 = R_seg1_S1.transpose() * (-c1);
  sim.r2 = R_seg2_S2.transpose() * (-c2);
  sim.q_BG = randomRotation(rng);
  const double mis = o.misalignment_deg * kRadPerDeg;
  sim.q_S1R1 = randomRotationOfAngle(rng, mis);
  sim.q_S2R2 = randomRotationOfAngle(rng, mis);

  const SensorGrade& g = o.grade;
  Vec3 b1 = randomSigns(rng, g.gyr_bias), b2 = randomSigns(rng, g.gyr_bias);
  sim.acc_bias1 = randomSigns(rng, g.acc_bias);
  sim.acc_bias2 = randomSigns(rng, g.acc_bias);
  if (o.vary) {
    auto uniform3 = [&](double m) { return Vec3(m * U(rng), m * U(rng), m * U(rng)); };
    b1 = uniform3(g.gyr_bias_max);
    b2 = uniform3(g.gyr_bias_max);
    sim.acc_bias1 = uniform3(g.acc_bias_max);
    sim.acc_bias2 = uniform3(g.acc_bias_max);
  }
  sim.gyr_bias1_start = b1;
  sim.gyr_bias2_start = b2;

  const double dt = 1.0 / o.rate_hz;
  const auto n = static_cast<std::size_t>(std::floor(o.duration_s * o.rate_hz + 1e-9));
  ImuTrial& tr = sim.trial;
  tr.source = "simulate:" + o.motion;
  tr.resize(n);
  tr.rate_hz = o.rate_hz;
  sim.q_GS1.resize(n);
  sim.q_GS2.resize(n);
  sim.q_BR1.resize(n);
  sim.q_BR2.resize(n);
  sim.anatomical_deg.resize(n);
  sim.q_S1F = Quat(R_seg1_S1.transpose()).normalized();
  sim.q_S2T = Quat(R_seg2_S2.transpose()).normalized();
  double last_cycles = std::numeric_limits<double>::quiet_NaN(), last_t = 0.0;
  const Vec3 g_G(0.0, 0.0, -kGravity);
  const double rw = g.gyr_bias_rw * std::sqrt(dt);
  auto noise3 = [&](double s) { return Vec3(s * N(rng), s * N(rng), s * N(rng)); };
  std::vector<Vec3> gb1(o.resampled() ? n : 0), gb2(o.resampled() ? n : 0);

  for (std::size_t k = 0; k < n; ++k) {
    const double t = static_cast<double>(k) * dt;
    const MotionState ms = motion->at(t);
    const auto c = static_cast<Eigen::Index>(k);
    const Mat3 R_GS1 = ms.seg1.R * R_seg1_S1;
    const Mat3 R_GS2 = ms.seg2.R * R_seg2_S2;
    const Vec3 w1 = R_seg1_S1.transpose() * ms.seg1.w, dw1 = R_seg1_S1.transpose() * ms.seg1.dw;
    const Vec3 w2 = R_seg2_S2.transpose() * ms.seg2.w, dw2 = R_seg2_S2.transpose() * ms.seg2.dw;
    const Vec3 a_S1 = ms.a_jc_G - R_GS1 * (dw1.cross(sim.r1) + w1.cross(w1.cross(sim.r1)));
    const Vec3 a_S2 = ms.a_jc_G - R_GS2 * (dw2.cross(sim.r2) + w2.cross(w2.cross(sim.r2)));
    tr.t[k] = t;
    tr.gyr1.col(c) = w1 + b1 + noise3(g.gyr_noise);
    tr.gyr2.col(c) = w2 + b2 + noise3(g.gyr_noise);
    if (o.resampled()) {
      gb1[k] = b1;
      gb2[k] = b2;
    }
    tr.acc1.col(c) = R_GS1.transpose() * (a_S1 - g_G) + sim.acc_bias1 + noise3(g.acc_noise);
    tr.acc2.col(c) = R_GS2.transpose() * (a_S2 - g_G) + sim.acc_bias2 + noise3(g.acc_noise);
    b1 += noise3(rw);
    b2 += noise3(rw);
    sim.q_GS1[k] = Quat(R_GS1).normalized();
    sim.q_GS2[k] = Quat(R_GS2).normalized();
    sim.q_BR1[k] = sim.q_BG * sim.q_GS1[k] * sim.q_S1R1;
    sim.q_BR2[k] = sim.q_BG * sim.q_GS2[k] * sim.q_S2R2;
    sim.anatomical_deg[k] = kneeAngles(ms.seg1.R.transpose() * ms.seg2.R, Side::Left) * kDegPerRad;
    // A heel strike where the stride count passes an integer (interpolated).
    if (std::isfinite(ms.gait_cycles) && std::isfinite(last_cycles) &&
        std::floor(ms.gait_cycles) > std::floor(last_cycles) && ms.gait_amplitude > 0.05) {
      const double whole = std::floor(ms.gait_cycles);
      const double w = (whole - last_cycles) / (ms.gait_cycles - last_cycles);
      sim.heel_strikes_s.push_back(last_t + w * (t - last_t));
      sim.heel_strike_amplitude.push_back(ms.gait_amplitude);
    }
    last_cycles = ms.gait_cycles;
    last_t = t;
  }
  sim.gyr_bias1_end = b1;
  sim.gyr_bias2_end = b2;
  if (o.resampled()) {
    // The channels again, as a recorder samples them (SimulationOptions):
    // the noise-free reading at each native instant, its bias and noise,
    // then interpolated onto the grid. (Noise drawn from its own stream:
    // the set-up above stays as without these options.)
    std::mt19937_64 srng(o.seed * 40503ULL + 7ULL);
    auto snoise = [&](double s) { return Vec3(s * N(srng), s * N(srng), s * N(srng)); };
    const auto reading = [&](double t, int sensor, bool acc) -> Vec3 {
      const MotionState ms = motion->at(std::clamp(t, 0.0, o.duration_s));
      const Mat3& R_seg_S = sensor == 1 ? R_seg1_S1 : R_seg2_S2;
      const ChainKinematics& seg = sensor == 1 ? ms.seg1 : ms.seg2;
      const Vec3& r = sensor == 1 ? sim.r1 : sim.r2;
      const Vec3 w = R_seg_S.transpose() * seg.w;
      if (!acc) return w;
      const Vec3 dw = R_seg_S.transpose() * seg.dw;
      const Mat3 R_GS = seg.R * R_seg_S;
      const Vec3 a_S = ms.a_jc_G - R_GS * (dw.cross(r) + w.cross(w.cross(r)));
      return R_GS.transpose() * (a_S - g_G);
    };
    const auto resample = [&](int sensor, bool acc) {
      const double f = (acc ? o.acc_native_hz : o.gyr_native_hz) > 0.0
                           ? (acc ? o.acc_native_hz : o.gyr_native_hz)
                           : o.rate_hz;
      const double lag = acc ? (sensor == 1 ? o.acc_lag1_s : o.acc_lag2_s) : 0.0;
      const double T = static_cast<double>(n) * dt;
      const auto m = static_cast<std::size_t>(std::ceil(T * f)) + 2;
      std::vector<Vec3> v(m);
      for (std::size_t j = 0; j < m; ++j) {
        const double stamp = static_cast<double>(j) / f;
        const double when = stamp - lag + (o.jitter_s > 0.0 ? o.jitter_s * N(srng) : 0.0);
        const auto k = static_cast<std::size_t>(
            std::clamp(std::floor(std::max(stamp, 0.0) * o.rate_hz), 0.0, static_cast<double>(n - 1)));
        v[j] = reading(when, sensor, acc) +
               (acc ? Vec3(sensor == 1 ? sim.acc_bias1 : sim.acc_bias2)
                    : Vec3(sensor == 1 ? gb1[k] : gb2[k])) +
               snoise(acc ? g.acc_noise : g.gyr_noise);
      }
      Eigen::Matrix3Xd out(3, static_cast<Eigen::Index>(n));
      for (std::size_t k = 0; k < n; ++k) {
        const double p = static_cast<double>(k) * dt * f;
        const auto j = std::min(static_cast<std::size_t>(std::floor(p + 1e-9)), m - 2);
        const double u = o.interp == "hold" ? 0.0 : std::clamp(p - static_cast<double>(j), 0.0, 1.0);
        out.col(static_cast<Eigen::Index>(k)) = (1.0 - u) * v[j] + u * v[j + 1];
      }
      return out;
    };
    tr.acc1 = resample(1, true);
    tr.acc2 = resample(2, true);
    tr.gyr1 = resample(1, false);
    tr.gyr2 = resample(2, false);
  }
  return sim;
}

LimbSimulation simulateLimb(const SimulationOptions& o) {
  const auto motion = checkedMotion(o);
  motion->requireLimb();
  if (o.resampled()) {
    throw InputError::badSetting(Setting::Rate,
                                 "native channel rates, accelerometer lags and jitter are for "
                                 "two-sensor trials (not a limb) so far");
  }
  if (o.both_legs && !motion->hasRightLeg()) {
    throw InputError::badSetting(Setting::Motion, "both legs: gait and jog so far, not '" +
                                                      o.motion + "'");
  }
  constexpr int L = LimbState::kSegments;  // the left leg's, with the pelvis
  const int S = o.both_legs ? L + 3 : L;
  const auto at = [](int i) { return static_cast<std::size_t>(i); };
  std::mt19937_64 rng(o.seed * 2654435761ULL + 11ULL);
  // The right leg's own stream: the left leg's four sensors stay as
  // without it.
  std::mt19937_64 rng_r(o.seed * 2654435761ULL + 37ULL);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  std::normal_distribution<double> N(0.0, 1.0);
  // (A normal distribution keeps the second value of a pair: one per stream.)
  std::normal_distribution<double> N_r(0.0, 1.0);

  LimbSimulation sim;
  sim.options = o;
  ChainTrial& tr = sim.trial;
  tr.source = "simulate:" + o.motion + (o.both_legs ? " (both legs)" : " (limb)");
  tr.names = {"pelvis", "thigh_l", "shank_l", "foot_l"};
  for (std::size_t j = 1; j < L; ++j) sim.spec.joints.push_back({j - 1, j});
  if (o.both_legs) {
    tr.names.insert(tr.names.end(), {"thigh_r", "shank_r", "foot_r"});
    sim.spec.joints.push_back({0, 4});
    sim.spec.joints.push_back({4, 5});
    sim.spec.joints.push_back({5, 6});
  }
  // Mounting and position of each sensor on its segment (relative to the
  // segment's origin, segment frame); with vary, the thigh and shank
  // sensors anywhere over the middle of the segment. The right leg's
  // nominal places are the left's mirrored (y turned).
  std::vector<Mat3> R_seg_S(at(S));
  std::vector<Vec3> c(at(S));
  for (int i = 0; i < L; ++i) {
    R_seg_S[at(i)] = randomRotation(rng).toRotationMatrix();
    c[at(i)] = motion->limb_sensor_from_origin[i] +
               Vec3(0.02 * U(rng), 0.02 * U(rng), 0.03 * U(rng));
  }
  if (o.vary) {
    std::uniform_real_distribution<double> along(0.2, 0.8);
    for (int i : {1, 2}) c[at(i)].z() = along(rng) * motion->limb_distal_joint[i].z();
  }
  for (int i = L; i < S; ++i) {
    const int left = i - L + 1;  // thigh_l, shank_l, foot_l
    Vec3 nominal = motion->limb_sensor_from_origin[left];
    nominal.y() = -nominal.y();
    R_seg_S[at(i)] = randomRotation(rng_r).toRotationMatrix();
    c[at(i)] = nominal + Vec3(0.02 * U(rng_r), 0.02 * U(rng_r), 0.03 * U(rng_r));
    if (o.vary && left < 3) {
      std::uniform_real_distribution<double> along(0.2, 0.8);
      c[at(i)].z() = along(rng_r) * motion->limb_distal_joint[left].z();
    }
  }
  // r to the proximal joint (the origin) and to the distal one: the
  // parent's joint is its distal one, the pelvis's for the right leg its
  // right hip.
  for (const ChainLink& l : sim.spec.joints) {
    const int p = static_cast<int>(l.parent), ch = static_cast<int>(l.child);
    const Vec3 joint = p == 0 && ch == L ? motion->right_hip_in_pelvis
                       : p >= L          ? motion->limb_distal_joint[p - L + 1]
                                         : motion->limb_distal_joint[p];
    sim.r_parent.push_back(R_seg_S[at(p)].transpose() * (joint - c[at(p)]));
    sim.r_child.push_back(R_seg_S[at(ch)].transpose() * (-c[at(ch)]));
  }
  const SensorGrade& g = o.grade;
  std::vector<Vec3> b(at(S));
  for (int i = 0; i < S; ++i) {
    std::mt19937_64& r = i < L ? rng : rng_r;
    if (o.vary) {
      auto uniform3 = [&](double m) { return Vec3(m * U(r), m * U(r), m * U(r)); };
      b[at(i)] = uniform3(g.gyr_bias_max);
      sim.acc_bias.push_back(uniform3(g.acc_bias_max));
    } else {
      b[at(i)] = randomSigns(r, g.gyr_bias);
      sim.acc_bias.push_back(randomSigns(r, g.acc_bias));
    }
  }
  sim.gyr_bias_start = b;

  const double dt = 1.0 / o.rate_hz;
  const auto n = static_cast<std::size_t>(std::floor(o.duration_s * o.rate_hz + 1e-9));
  const auto nc = static_cast<Eigen::Index>(n);
  tr.rate_hz = o.rate_hz;
  tr.t.resize(n);
  tr.acc.assign(at(S), Eigen::Matrix3Xd(3, nc));
  tr.gyr.assign(at(S), Eigen::Matrix3Xd(3, nc));
  sim.q_GS.assign(at(S), std::vector<Quat>(n));
  sim.knee_deg.resize(n);
  sim.q_S1F = Quat(R_seg_S[1].transpose()).normalized();
  sim.q_S2T = Quat(R_seg_S[2].transpose()).normalized();
  if (o.both_legs) {
    sim.knee_r_deg.resize(n);
    sim.q_S1F_r = Quat(R_seg_S[at(L)].transpose()).normalized();
    sim.q_S2T_r = Quat(R_seg_S[at(L + 1)].transpose()).normalized();
  }
  const Vec3 g_G(0.0, 0.0, -kGravity);
  const double rw = g.gyr_bias_rw * std::sqrt(dt);
  auto noise3 = [&](std::mt19937_64& r, double sd) {
    std::normal_distribution<double>& n3 = &r == &rng ? N : N_r;
    return Vec3(sd * n3(r), sd * n3(r), sd * n3(r));
  };
  for (std::size_t k = 0; k < n; ++k) {
    const double t = static_cast<double>(k) * dt;
    const LimbState ls = motion->limbAt(t);
    const auto col = static_cast<Eigen::Index>(k);
    tr.t[k] = t;
    for (int i = 0; i < S; ++i) {
      const bool right = i >= L;
      std::mt19937_64& r = right ? rng_r : rng;
      const ChainKinematics& seg = right ? ls.right[i - L] : ls.seg[i];
      const Vec3& a_origin = right ? ls.a_right_origin_G[i - L] : ls.a_origin_G[i];
      const Mat3& Rs = R_seg_S[at(i)];
      const Vec3& ci = c[at(i)];
      const Mat3 R_GS = seg.R * Rs;
      const Vec3 w = Rs.transpose() * seg.w;
      // The sensor at c in the segment: a_S = a_origin + R (dw x c + w x (w x c)).
      const Vec3 a_S = a_origin + seg.R * (seg.dw.cross(ci) + seg.w.cross(seg.w.cross(ci)));
      tr.gyr[at(i)].col(col) = w + b[at(i)] + noise3(r, g.gyr_noise);
      tr.acc[at(i)].col(col) = R_GS.transpose() * (a_S - g_G) + sim.acc_bias[at(i)] + noise3(r, g.acc_noise);
      b[at(i)] += noise3(r, rw);
      sim.q_GS[at(i)][k] = Quat(R_GS).normalized();
    }
    // The thigh and shank are the two-segment motion's (LimbMotion::limbAt).
    sim.knee_deg[k] = kneeAngles(ls.seg[1].R.transpose() * ls.seg[2].R, Side::Left) * kDegPerRad;
    if (o.both_legs) {
      sim.knee_r_deg[k] = kneeAngles(ls.right[0].R.transpose() * ls.right[1].R, Side::Right) * kDegPerRad;
    }
  }
  sim.gyr_bias_end = b;
  // The reference's misalignments from their own generator: the trial is
  // the same as before the limb had a reference.
  std::mt19937_64 ref_rng(o.seed * 2654435761ULL + 23ULL);
  sim.q_BG = randomRotation(ref_rng);
  for (int i = 0; i < S; ++i) {
    sim.q_SR.push_back(randomRotationOfAngle(ref_rng, o.misalignment_deg * kRadPerDeg));
  }
  return sim;
}

Json LimbSimulation::metadata() const {
  using Value = Json;
  const SimulationOptions& o = options;
  Value m = simulationJson(o, trial.size(), "jointkin simulate (lower limb)");
  m["sensors"] = trial.names;
  m["sensor_errors"] = sensorErrorsJson(o);
  m["gravity_m_s2"] = kGravity;
  Value& b = m["sensor_biases"];
  for (std::size_t i = 0; i < trial.sensors(); ++i) {
    Value& e = b[trial.names[i]];
    e["acc_bias"] = acc_bias[i];
    e["gyr_bias_start"] = gyr_bias_start[i];
    e["gyr_bias_end"] = gyr_bias_end[i];
  }
  Value joints = Value::array();
  for (std::size_t j = 0; j < spec.joints.size(); ++j) {
    Value e = Value::object();
    e["name"] = ChainSpec::jointName(trial.names, spec.joints[j]);
    e["parent"] = trial.names[spec.joints[j].parent];
    e["child"] = trial.names[spec.joints[j].child];
    e["r_parent"] = r_parent[j];
    e["r_child"] = r_child[j];
    joints.push_back(e);
  }
  m["joints"] = joints;
  m["truth"] = "PREFIX_truth.csv: per joint q = q_GSparent* q_GSchild; the knee's anatomical angles";
  m["misalignment_deg"] = o.misalignment_deg;
  m["q_BG"] = json::quat(positiveW(q_BG));
  Value& sr = m["q_SR"];
  for (std::size_t i = 0; i < q_SR.size(); ++i) sr[trial.names[i]] = json::quat(positiveW(q_SR[i]));
  m["reference"] = "PREFIX_ref.csv: NAME_q = q_BR of NAME's body = q_BG q_GS q_SR";
  const auto knee = [&](const char* side, std::size_t joint, const Quat& F, const Quat& T) {
    Value a = Value::object();
    a["side"] = side;
    a["joint"] = ChainSpec::jointName(trial.names, spec.joints[joint]);
    a["q_S1F"] = json::quat(positiveW(F));
    a["q_S2T"] = json::quat(positiveW(T));
    a["j1"] = Vec3(F * Vec3::UnitY());
    a["j2"] = Vec3(T * Vec3::UnitY());
    return a;
  };
  m["anatomical"] = knee("left", 1, q_S1F, q_S2T);
  if (!knee_r_deg.empty()) m["anatomical_right"] = knee("right", 4, q_S1F_r, q_S2T_r);
  return m;
}

void writeLimbSimulation(const LimbSimulation& sim, const std::string& prefix) {
  std::vector<std::string> joints;
  std::vector<std::vector<Quat>> q(sim.spec.joints.size(), std::vector<Quat>(sim.trial.size()));
  for (std::size_t j = 0; j < sim.spec.joints.size(); ++j) {
    joints.push_back(ChainSpec::jointName(sim.trial.names, sim.spec.joints[j]));
    for (std::size_t k = 0; k < sim.trial.size(); ++k) q[j][k] = sim.relative(j, k);
  }
  std::vector<std::pair<std::string, std::vector<double>>> knee;
  // thigh_l-shank_l, and with both legs thigh_r-shank_r.
  for (const auto& [kj, deg] : {std::pair{joints[1], &sim.knee_deg},
                                std::pair{joints.size() > 4 ? joints[4] : std::string(), &sim.knee_r_deg}}) {
    if (deg->empty()) continue;
    for (int a = 0; a < 3; ++a) {
      knee.emplace_back(kj + "_" + kAnatomicalAxes[a] + "_deg", std::vector<double>());
      for (const Vec3& x : *deg) knee.back().second.push_back(x[a]);
    }
  }
  const std::string truth = formatQuaternionTable(sim.trial.t, joints, q, 12, knee);
  std::vector<std::vector<Quat>> q_BR(sim.trial.sensors(), std::vector<Quat>(sim.trial.size()));
  for (std::size_t i = 0; i < q_BR.size(); ++i) {
    for (std::size_t k = 0; k < sim.trial.size(); ++k) q_BR[i][k] = sim.q_BG * sim.q_GS[i][k] * sim.q_SR[i];
  }
  writeFileAtomically(prefix + ".csv", formatChainCsv(sim.trial));
  writeFileAtomically(prefix + "_ref.csv", formatQuaternionTable(sim.trial.t, sim.trial.names, q_BR, 12));
  writeFileAtomically(prefix + "_truth.csv", truth);
  writeFileAtomically(prefix + ".json", json::dump(sim.metadata(), 1) + "\n");
  if (sim.trial.sensors() > LimbState::kSegments) {
    std::string tree = "# jointkin simulate (both legs): parent child, one joint per line\n";
    for (const ChainLink& l : sim.spec.joints) {
      tree += sim.trial.names[l.parent] + " " + sim.trial.names[l.child] + "\n";
    }
    writeFileAtomically(prefix + "_tree.txt", tree);
  }
}

Json Simulation::metadata() const {
  using Value = Json;
  const SimulationOptions& o = options;
  Value m = simulationJson(o, trial.size(), "jointkin simulate");
  m["joint_dof"] = o.dof > 0 ? o.dof : (o.motion == "robot" ? 2 : o.motion == "pendulum" ? 1 : 3);
  if (o.resampled()) {
    Value& sm = m["sampling"];
    sm["acc_native_hz"] = o.acc_native_hz > 0.0 ? o.acc_native_hz : o.rate_hz;
    sm["gyr_native_hz"] = o.gyr_native_hz > 0.0 ? o.gyr_native_hz : o.rate_hz;
    sm["interp"] = o.interp;
    sm["acc_lag_s"] = std::vector<double>{o.acc_lag1_s, o.acc_lag2_s};
    sm["jitter_s"] = o.jitter_s;
  }
  m["r1"] = r1;
  m["r2"] = r2;
  m["sensor_errors"] = sensorErrorsJson(o);
  m["gyr_bias1_start"] = gyr_bias1_start;
  m["gyr_bias2_start"] = gyr_bias2_start;
  m["gyr_bias1_end"] = gyr_bias1_end;
  m["gyr_bias2_end"] = gyr_bias2_end;
  m["acc_bias1"] = acc_bias1;
  m["acc_bias2"] = acc_bias2;
  m["gravity_m_s2"] = kGravity;
  m["misalignment_deg"] = o.misalignment_deg;
  m["q_S1R1"] = json::quat(positiveW(q_S1R1));
  m["q_S2R2"] = json::quat(positiveW(q_S2R2));
  m["q_BG"] = json::quat(positiveW(q_BG));
  m["reference"] = "q1/q2 = q_BR1/q_BR2 = q_BG q_GSi q_SiRi";
  Value& a = m["anatomical"];
  a["side"] = "left";
  a["q_S1F"] = json::quat(positiveW(q_S1F));
  a["q_S2T"] = json::quat(positiveW(q_S2T));
  a["j1"] = Vec3(q_S1F * Vec3::UnitY());
  a["j2"] = Vec3(q_S2T * Vec3::UnitY());
  a["frames"] = "x anterior, y left, z up; angles 0 in the still start's stand (gait)";
  if (!heel_strikes_s.empty()) {
    a["heel_strikes_s"] = heel_strikes_s;
    a["heel_strike_amplitude"] = heel_strike_amplitude;
  }
  return m;
}

void writeSimulation(const Simulation& sim, const std::string& prefix) {
  const ImuTrial& tr = sim.trial;
  const std::size_t n = tr.size();
  std::string ref, truth;
  ref.reserve(n * 110);
  truth.reserve(n * 60);
  ref = "t,q1_w,q1_x,q1_y,q1_z,q2_w,q2_x,q2_y,q2_z\n";
  truth = "t,q_w,q_x,q_y,q_z,flexion_deg,adduction_deg,rotation_deg\n";
  auto addQuat = [](std::string& out, const Quat& q) {
    for (double c : quatToWxyz(positiveW(q))) {
      out += ',';
      appendNumber(out, c, 12);
    }
  };
  for (std::size_t k = 0; k < n; ++k) {
    appendNumber(ref, tr.t[k], 12);
    addQuat(ref, sim.q_BR1[k]);
    addQuat(ref, sim.q_BR2[k]);
    ref += '\n';
    appendNumber(truth, tr.t[k], 12);
    addQuat(truth, sim.q_S1S2(k));
    for (int i = 0; i < 3; ++i) {
      truth += ',';
      appendNumber(truth, sim.anatomical_deg[k][i] + 0.0, 12);  // no "-0"
    }
    truth += '\n';
  }
  const std::string csv = formatTrialCsv(tr);
  writeFileAtomically(prefix + ".csv", csv);
  writeFileAtomically(prefix + "_ref.csv", ref);
  writeFileAtomically(prefix + "_truth.csv", truth);
  writeFileAtomically(prefix + ".json", json::dump(sim.metadata(), 1) + "\n");
}

}  // namespace jointkin::sim
