#include "jointkin/simulate/motion.hpp"

#include <random>

#include "jointkin/error.hpp"

namespace jointkin::sim {

namespace {

const Vec3 kX = Vec3::UnitX(), kY = Vec3::UnitY(), kZ = Vec3::UnitZ();

/// Acceleration in G of a point fixed at p_seg in a segment frame, relative
/// to the segment's moving origin: d^2/dt^2 (R p) = R ([dw x] + [w x]^2) p.
Vec3 leverAcceleration(const ChainKinematics& k, const Vec3& p_seg) {
  return k.R * (k.dw.cross(p_seg) + k.w.cross(k.w.cross(p_seg)));
}

/// A smooth step of height `height` starting at t0, lasting `len` seconds.
struct Step {
  double t0, len, height;
  Jet2 at(Jet2 t) const { return height * smoothstep((t - Jet2(t0)) / len); }
  /// Integral over time of at(): a ramp.
  Jet2 integral(Jet2 t) const { return height * len * smoothstepIntegral((t - Jet2(t0)) / len); }
};

// ---------------------------------------------------------------------------
// Gait: walking with turns, cadence changes, standing pauses and turning on
// the spot. Segment 1 = thigh (hip above), segment 2 = shank; the hip's path
// is given at velocity level (only accelerations are needed).
class GaitMotion : public Motion {
 public:
  explicit GaitMotion(const MotionParams& p) : p_(p), dof_(p.dof > 0 ? p.dof : 3) {
    sensor1_from_jc_seg1 = Vec3(0.0, 0.075, 0.20);    // lateral thigh, mid-distance
    sensor2_from_jc_seg2 = Vec3(0.02, 0.055, -0.14);  // latero-cranial shank
    std::mt19937_64 rng(p.seed * 7919ULL + 17ULL);
    std::uniform_real_distribution<double> U(0.0, 1.0);
    auto u = [&](double a, double b) { return a + (b - a) * U(rng); };
    start_ = p.static_s;
    heading0_ = u(-kPi, kPi);
    f0_ = 0.9 * p.speed;
    double t = start_ + u(8.0, 14.0);
    while (t < p.duration_s - 4.0) {
      const double kind = U(rng);
      if (kind < 0.3) {
        // Standing pause; half of them turn on the spot.
        const double len = u(3.0, 6.0);
        const bool turn = U(rng) < 0.5;
        const double depth = turn ? 0.7 : 1.0;  // turning keeps a little stepping
        envelope_.push_back({t, 1.0, -depth});
        envelope_.push_back({t + len - 1.0, 1.0, depth});
        if (turn) heading_.push_back({t + 1.0, len - 2.0, (U(rng) < 0.5 ? -1 : 1) * u(2.4, 3.6)});
        t += len;
      } else if (kind < 0.7) {
        const double len = u(2.0, 4.0);
        heading_.push_back({t, len, (U(rng) < 0.5 ? -1 : 1) * u(0.8, 3.1)});
        t += len;
      } else {
        const double target = p.speed * u(0.72, 1.08);
        cadence_.push_back({t, 3.0, target - f0_ - cadenceSum()});
        t += 3.0;
      }
      t += u(6.0, 16.0);
    }
  }
  std::string name() const override { return "gait"; }

  MotionState at(double tv) const override {
    const Jet2 t = Jet2::time(tv);
    Jet2 e = smoothstep((t - Jet2(start_)) / 1.5);
    for (const auto& s : envelope_) e += s.at(t);
    Jet2 psi(heading0_);
    for (const auto& s : heading_) psi += s.at(t);
    Jet2 f(f0_);
    Jet2 cycles = f0_ * (t - Jet2(start_));
    for (const auto& s : cadence_) {
      f += s.at(t);
      cycles += s.integral(t);
    }
    const Jet2 phi = 2.0 * kPi * cycles;
    const Jet2 A = e * (f / 0.9);  // stride amplitude grows with cadence
    const Jet2 hip_flex = 0.06 * e + 0.40 * A * sin(phi);
    const Jet2 hip_add = 0.07 * A * sin(phi + Jet2(0.4));
    const Jet2 hip_rot = 0.09 * A * sin(phi + Jet2(1.1));
    const Jet2 knee_flex =
        A * (Jet2(0.62) + 0.42 * sin(phi - Jet2(1.9)) + 0.18 * sin(2.0 * phi + Jet2(0.8)));
    const Jet2 knee_var = 0.035 * A * sin(phi + Jet2(0.2));
    const Jet2 knee_rot = 0.10 * A * sin(phi - Jet2(0.5));

    std::vector<ElementaryRotation> chain = {
        {kZ, psi}, {kY, -hip_flex}, {kX, hip_add}, {kZ, hip_rot}};
    MotionState s;
    s.seg1 = evalChain(chain);
    chain.push_back({kY, knee_flex});
    if (dof_ >= 3) chain.push_back({kX, knee_var});
    if (dof_ >= 2) chain.push_back({kZ, knee_rot});
    s.seg2 = evalChain(chain);

    // Hip: forward velocity along the heading (acceleration = its first
    // derivative), lateral sway and vertical bounce given as positions.
    const Jet2 v_fwd = e * 1.4 * f * (Jet2(1.0) + 0.08 * sin(2.0 * phi));
    const Jet2 sway = 0.025 * A * sin(phi);
    const Jet2 bounce = 0.02 * A * cos(2.0 * phi);
    const Jet2 vx = v_fwd * cos(psi), vy = v_fwd * sin(psi);
    const Jet2 sx = -1.0 * sway * sin(psi), sy = sway * cos(psi);
    const Vec3 a_hip(vx.d + sx.dd, vy.d + sy.dd, bounce.dd);
    s.a_jc_G = a_hip + leverAcceleration(s.seg1, Vec3(0.0, 0.0, -kThighLength));
    return s;
  }

 private:
  double cadenceSum() const {
    double s = 0.0;
    for (const auto& c : cadence_) s += c.height;
    return s;
  }
  static constexpr double kThighLength = 0.44;  // hip to knee [m]
  MotionParams p_;
  int dof_ = 3;
  double start_ = 0.0, heading0_ = 0.0, f0_ = 0.9;
  std::vector<Step> envelope_, heading_, cadence_;
};

// ---------------------------------------------------------------------------
// Robot: a manipulator drawing a repetitive eight (paper Fig. 5). Link 1 turns
// about a fixed base (j1 about z, j2 about y); the joint between the links
// has two axes (j3 about y, j4 about x). The eight: j1 and j4 at the cycle
// frequency, j2 and j3 at twice it.
class RobotMotion : public Motion {
 public:
  explicit RobotMotion(const MotionParams& p) : p_(p), dof_(p.dof > 0 ? p.dof : 2) {
    sensor1_from_jc_seg1 = Vec3(0.03, 0.0, -0.16);  // on link 1, below the elbow
    sensor2_from_jc_seg2 = Vec3(0.03, 0.0, 0.18);   // on link 2, beyond the elbow
  }
  std::string name() const override { return "robot"; }

  MotionState at(double tv) const override {
    const Jet2 t = Jet2::time(tv);
    const Jet2 e = smoothstep((t - Jet2(p_.static_s)) / 1.0);
    const double omega = 2.0 * kPi / kPeriod * p_.speed;  // cycle rate [rad/s]
    // The phase rate ramps up from 0 over one second.
    const Jet2 phi = omega * smoothstepIntegral(t - Jet2(p_.static_s));
    const Jet2 j1 = 0.70 * e * sin(phi);
    const Jet2 j2 = Jet2(0.3) + 0.35 * e * sin(2.0 * phi);
    const Jet2 j3 = Jet2(0.8) + 0.45 * e * sin(2.0 * phi + Jet2(0.7));
    const Jet2 j4 = 0.35 * e * sin(phi + Jet2(0.3));
    std::vector<ElementaryRotation> chain = {{kZ, j1}, {kY, j2}};
    MotionState s;
    s.seg1 = evalChain(chain);
    chain.push_back({kY, j3});
    if (dof_ >= 2) chain.push_back({kX, j4});
    if (dof_ >= 3) chain.push_back({kZ, 0.4 * e * sin(phi + Jet2(1.2))});
    s.seg2 = evalChain(chain);
    s.a_jc_G = leverAcceleration(s.seg1, Vec3(0.0, 0.0, kLink1));
    return s;
  }

 private:
  static constexpr double kPeriod = 5.0;  // one eight at speed 1 [s]
  static constexpr double kLink1 = 0.32;  // base pivot to the joint [m]
  MotionParams p_;
  int dof_ = 2;
};

// ---------------------------------------------------------------------------
// Arbitrary: smooth random 3-D rotation of both segments (segment 1 with a
// slow heading drift) and a moving joint centre; sums of random sinusoids.
class ArbitraryMotion : public Motion {
 public:
  explicit ArbitraryMotion(const MotionParams& p) : p_(p), dof_(p.dof > 0 ? p.dof : 3) {
    std::mt19937_64 rng(p.seed * 104729ULL + 3ULL);
    std::uniform_real_distribution<double> U(0.0, 1.0);
    auto u = [&](double a, double b) { return a + (b - a) * U(rng); };
    auto sines = [&](double amp_max, double f_max) {
      std::vector<Sine> s(3);
      for (auto& c : s)
        c = {amp_max / 3.0 * u(0.5, 1.0), 2.0 * kPi * u(0.08, f_max) * p.speed, u(-kPi, kPi)};
      return s;
    };
    drift_ = u(-0.3, 0.3);
    const double amps1[3] = {1.2, 0.9, 0.9}, amps2[3] = {1.0, 0.8, 0.7};
    for (int k = 0; k < 3; ++k) {
      seg1_[k] = sines(amps1[k], 0.9);
      seg2_[k] = sines(amps2[k], 1.1);
      jc_[k] = sines(0.35, 0.7);
    }
  }
  std::string name() const override { return "arbitrary"; }

  MotionState at(double tv) const override {
    const Jet2 t = Jet2::time(tv);
    const Jet2 tm = t - Jet2(p_.static_s);
    const Jet2 e = smoothstep(tm / 1.5);
    auto eval = [&](const std::vector<Sine>& s) {
      Jet2 v(0.0);
      for (const auto& c : s)
        v += c.amp * (sin(c.omega * tm + Jet2(c.phase)) - Jet2(std::sin(c.phase)));
      return e * v;
    };
    std::vector<ElementaryRotation> chain = {
        {kZ, eval(seg1_[0]) + drift_ * e * tm}, {kY, eval(seg1_[1])}, {kX, eval(seg1_[2])}};
    MotionState s;
    s.seg1 = evalChain(chain);
    chain.push_back({kX, eval(seg2_[0])});
    if (dof_ >= 2) chain.push_back({kY, eval(seg2_[1])});
    if (dof_ >= 3) chain.push_back({kZ, eval(seg2_[2])});
    s.seg2 = evalChain(chain);
    s.a_jc_G = Vec3(eval(jc_[0]).dd, eval(jc_[1]).dd, eval(jc_[2]).dd);
    return s;
  }

 private:
  struct Sine {
    double amp, omega, phase;
  };
  MotionParams p_;
  int dof_ = 3;
  double drift_ = 0.0;
  std::vector<Sine> seg1_[3], seg2_[3], jc_[3];
};

}  // namespace

const std::vector<std::string>& motionNames() {
  static const std::vector<std::string> names = {"gait", "robot", "arbitrary"};
  return names;
}

std::unique_ptr<Motion> makeMotion(const std::string& name, const MotionParams& params) {
  if (name == "gait") return std::make_unique<GaitMotion>(params);
  if (name == "robot") return std::make_unique<RobotMotion>(params);
  if (name == "arbitrary") return std::make_unique<ArbitraryMotion>(params);
  throw InputError("--motion", 0, 0,
                   "unknown motion '" + name + "' (use gait, robot or arbitrary)");
}

}  // namespace jointkin::sim
