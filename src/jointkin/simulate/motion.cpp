#include "jointkin/simulate/motion.hpp"

#include <random>
#include <stdexcept>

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

/// A bump 64 s^3 (1 - s)^3 on s in [0, 1] (peak 1 at s = 1/2), 0 outside;
/// continuous up to the second derivative.
Jet2 bump(Jet2 s) {
  if (s.v <= 0.0 || s.v >= 1.0) return {0.0};
  const Jet2 u = s * (Jet2(1.0) - s);
  return 64.0 * u * u * u;
}

/// Segment 1 from `chain` (the rotations down to the thigh), segment 2 with
/// the knee added: flexion about y, ab/adduction about x (3 DoF), rotation
/// about z (2 or more DoF).
void addKnee(std::vector<ElementaryRotation>& chain, const Jet2& flex, const Jet2& var,
             const Jet2& rot, int dof) {
  chain.push_back({kY, flex});
  if (dof >= 3) chain.push_back({kX, var});
  if (dof >= 2) chain.push_back({kZ, rot});
}

void kneeSegments(std::vector<ElementaryRotation> chain, const Jet2& flex, const Jet2& var,
                  const Jet2& rot, int dof, MotionState* s) {
  s->seg1 = evalChain(chain);
  addKnee(chain, flex, var, rot, dof);
  s->seg2 = evalChain(chain);
}

/// Draws a motion's parameters: uniform in [a, b] with MotionParams::vary,
/// else the middle of the range (one fixed set-up).
class ParamDraw {
 public:
  ParamDraw(const MotionParams& p, unsigned long long salt)
      : vary_(p.vary), rng_(p.seed * salt + 29ULL) {}
  double operator()(double a, double b) { return vary_ ? a + (b - a) * U_(rng_) : 0.5 * (a + b); }
  /// Always drawn (e.g. a heading), vary or not.
  double always(double a, double b) { return a + (b - a) * U_(rng_); }

 private:
  bool vary_;
  std::mt19937_64 rng_;
  std::uniform_real_distribution<double> U_{0.0, 1.0};
};

/// Phase x in [-pi, pi) around a multiple of 2 pi (its derivatives unchanged).
Jet2 wrapPhase(Jet2 x) {
  return x - Jet2(2.0 * kPi * std::floor((x.v + kPi) / (2.0 * kPi)));
}

/// The foot below the knee of `chain` (the rotations down to the thigh):
/// the knee's rotations (addKnee), then the ankle's dorsiflexion (about y,
/// the foot's toes up) and inversion (about x).
ChainKinematics footSegment(std::vector<ElementaryRotation> chain, const Jet2& flex, const Jet2& var,
                            const Jet2& rot, int dof, const Jet2& dorsi, const Jet2& inv) {
  addKnee(chain, flex, var, rot, dof);
  chain.push_back({kY, -dorsi});
  chain.push_back({kX, inv});
  return evalChain(chain);
}

/// A motion with a four-segment limb: both forms from one evaluation; the
/// limb's thigh and shank are the two segments, its knee centre their joint
/// centre.
class LimbMotion : public Motion {
 public:
  MotionState at(double tv) const override { return evaluate(tv, nullptr); }
  bool hasLimb() const override { return true; }
  LimbState limbAt(double tv) const override {
    LimbState l;
    const MotionState s = evaluate(tv, &l);
    l.seg[1] = s.seg1;
    l.seg[2] = s.seg2;
    l.a_origin_G[2] = s.a_jc_G;
    return l;
  }

 protected:
  /// The two segments at tv; with `limb`, also the pelvis, the foot and the
  /// hip's and the ankle's accelerations (a_origin_G[0, 1, 3]).
  virtual MotionState evaluate(double tv, LimbState* limb) const = 0;
};

// ---------------------------------------------------------------------------
// Gait: walking (or jogging) with turns, cadence changes, standing pauses and
// turning on the spot. Segment 1 = thigh (hip above), segment 2 = shank; the
// hip's path is given at velocity level (only accelerations are needed).
// With MotionParams::vary the gait's parameters are drawn per seed and heel
// strikes add short transients: a zero-mean vertical acceleration pulse at
// the hip (second derivative of a Gaussian, 8-15 ms) and a quick knee-flexion
// kink (1-3 deg over 15-30 ms), so the signals have content well above 10 Hz
// as recorded gait does.
class GaitMotion : public LimbMotion {
 public:
  GaitMotion(const MotionParams& p, bool jog)
      : p_(p), jog_(jog), dof_(p.dof > 0 ? p.dof : 3) {
    sensor1_from_jc_seg1 = Vec3(0.0, 0.075, 0.20);    // lateral thigh, mid-distance
    sensor2_from_jc_seg2 = Vec3(0.02, 0.055, -0.14);  // latero-cranial shank
    std::mt19937_64 rng(p.seed * 7919ULL + 17ULL);
    std::uniform_real_distribution<double> U(0.0, 1.0);
    auto u = [&](double a, double b) { return a + (b - a) * U(rng); };
    start_ = p.static_s;
    heading0_ = u(-kPi, kPi);
    f0_ = 0.9 * p.speed;
    f_ref_ = 0.9;
    if (p.vary || jog) {
      // Drawn after the draws above, so vary keeps the heading of the seed.
      f0_ = (jog ? u(1.25, 1.5) : u(0.7, 1.1)) * p.speed;
      f_ref_ = f0_;
      stride_ = jog ? u(1.8, 2.6) : u(1.1, 1.6);
      knee_var_ = u(2.0, 10.0) * kRadPerDeg;
      knee_rot_ = u(2.0, 10.0) * kRadPerDeg;
      knee_amp_ = jog ? u(1.15, 1.35) : u(0.85, 1.15);
      impact_acc_ = jog ? u(20.0, 40.0) : u(8.0, 20.0);
      impact_acc_width_ = u(0.008, 0.015);
      impact_knee_ = (jog ? u(2.0, 4.0) : u(1.0, 3.0)) * kRadPerDeg;
      impact_knee_width_ = u(0.015, 0.03);
      bounce_ = jog ? u(0.04, 0.07) : u(0.015, 0.03);
    }
    const bool varied = p.vary || jog;
    double t = start_ + u(8.0, 14.0);
    while (t < p.duration_s - 4.0) {
      const double kind = U(rng);
      if (kind < (jog ? 0.12 : 0.3)) {
        // Standing pause; half of them turn on the spot.
        const double len = varied ? u(5.0, 20.0) : u(3.0, 6.0);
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
        const double target = varied ? f0_ * u(0.85, 1.15) : p.speed * u(0.72, 1.08);
        cadence_.push_back({t, 3.0, target - f0_ - cadenceSum()});
        t += 3.0;
      }
      t += u(6.0, 16.0);
    }
    drawLimb(p);
  }
  std::string name() const override { return jog_ ? "jog" : "gait"; }

 private:
  MotionState evaluate(double tv, LimbState* limb) const override {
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
    const Jet2 A = e * (f / f_ref_);  // stride amplitude grows with cadence
    const Jet2 hip_flex = 0.06 * e + 0.40 * A * sin(phi);
    const Jet2 hip_add = 0.07 * A * sin(phi + Jet2(0.4));
    const Jet2 hip_rot = 0.09 * A * sin(phi + Jet2(1.1));
    Jet2 knee_flex = knee_amp_ * A *
                     (Jet2(0.62) + 0.42 * sin(phi - Jet2(1.9)) + 0.18 * sin(2.0 * phi + Jet2(0.8)));
    // Heel strike once per stride (phase 0 modulo 2 pi): Gaussian-shaped
    // transients of the hip's vertical acceleration and the knee flexion.
    Jet2 a_impact(0.0);
    if (impact_acc_ > 0.0) {
      const Jet2 x = wrapPhase(phi) / (2.0 * kPi * f_ref_);  // ~ seconds from the strike
      const Jet2 xa = x / impact_acc_width_, xk = x / impact_knee_width_;
      // (1 - x^2) exp(-x^2 / 2): zero mean, so the hip does not drift.
      a_impact = impact_acc_ * e * (Jet2(1.0) - xa * xa) * exp(-0.5 * xa * xa);
      knee_flex += impact_knee_ * e * exp(-0.5 * xk * xk);
    }
    const Jet2 knee_var = knee_var_ * A * sin(phi + Jet2(0.2));
    const Jet2 knee_rot = knee_rot_ * A * sin(phi - Jet2(0.5));

    std::vector<ElementaryRotation> chain = {
        {kZ, psi}, {kY, -hip_flex}, {kX, hip_add}, {kZ, hip_rot}};
    MotionState s;
    if (limb) {
      // Pelvis: the heading with rotation, obliquity and tilt over the
      // stride (Perry & Burnfield, Gait Analysis, ch. 8: about +-4, +-4 and
      // +-2 deg), the thigh keeping the two-segment motion's orientation.
      const Jet2 p_rot = pelvis_rot_ * A * sin(phi + Jet2(0.3));
      const Jet2 p_obl = pelvis_obl_ * A * sin(2.0 * phi + Jet2(1.2));
      const Jet2 p_tilt = pelvis_tilt_ * A * sin(2.0 * phi - Jet2(0.6));
      limb->seg[0] = evalChain({{kZ, psi}, {kZ, p_rot}, {kX, p_obl}, {kY, p_tilt}});
      // Ankle: dorsiflexion over the stride (plantarflexion at push-off) and
      // a little inversion; the foot follows the shank.
      const Jet2 dorsi = ankle_amp_ * A *
                         (Jet2(0.03) + 0.13 * sin(phi + Jet2(0.9)) + 0.07 * sin(2.0 * phi - Jet2(0.3)));
      const Jet2 inv = ankle_inv_ * A * sin(phi + Jet2(1.5));
      limb->seg[3] = footSegment(chain, knee_flex, knee_var, knee_rot, dof_, dorsi, inv);
    }
    kneeSegments(std::move(chain), knee_flex, knee_var, knee_rot, dof_, &s);

    // Hip: forward velocity along the heading (acceleration = its first
    // derivative), lateral sway and vertical bounce given as positions.
    const Jet2 v_fwd = e * stride_ * f * (Jet2(1.0) + 0.08 * sin(2.0 * phi));
    const Jet2 sway = 0.025 * A * sin(phi);
    const Jet2 bounce = bounce_ * A * cos(2.0 * phi);
    const Jet2 vx = v_fwd * cos(psi), vy = v_fwd * sin(psi);
    const Jet2 sx = -1.0 * sway * sin(psi), sy = sway * cos(psi);
    const Vec3 a_hip(vx.d + sx.dd, vy.d + sy.dd, bounce.dd + a_impact.v);
    s.a_jc_G = a_hip + leverAcceleration(s.seg1, Vec3(0.0, 0.0, -kThighLength));
    s.gait_cycles = cycles.v;
    s.gait_amplitude = e.v;
    if (limb) {
      limb->a_origin_G[0] = a_hip;
      limb->a_origin_G[1] = a_hip;
      limb->a_origin_G[3] = s.a_jc_G + leverAcceleration(s.seg2, limb_distal_joint[2]);
      rightLeg(e, A, phi, psi, a_hip, limb);
    }
    return s;
  }

  bool hasRightLeg() const override { return true; }

  /// The right leg: the left's motion half a stride later, mirrored about
  /// the sagittal plane (the rotations about x and z turned, so the right
  /// knee's anatomical angles are the left's pattern), from the right hip
  /// (right_hip_in_pelvis on the pelvis); its heel strikes' knee kinks at
  /// its own phase (the hip's impact pulse is the left's alone).
  void rightLeg(const Jet2& e, const Jet2& A, const Jet2& phi, const Jet2& psi, const Vec3& a_hip,
                LimbState* limb) const {
    const Jet2 ph = phi + Jet2(kPi);
    const Jet2 hip_flex = 0.06 * e + 0.40 * A * sin(ph);
    const Jet2 hip_add = -0.07 * A * sin(ph + Jet2(0.4));
    const Jet2 hip_rot = -0.09 * A * sin(ph + Jet2(1.1));
    Jet2 knee_flex = knee_amp_ * A *
                     (Jet2(0.62) + 0.42 * sin(ph - Jet2(1.9)) + 0.18 * sin(2.0 * ph + Jet2(0.8)));
    if (impact_acc_ > 0.0) {
      const Jet2 xk = wrapPhase(ph) / (2.0 * kPi * f_ref_) / impact_knee_width_;
      knee_flex += impact_knee_ * e * exp(-0.5 * xk * xk);
    }
    const Jet2 knee_var = -knee_var_ * A * sin(ph + Jet2(0.2));
    const Jet2 knee_rot = -knee_rot_ * A * sin(ph - Jet2(0.5));
    const Jet2 dorsi = ankle_amp_ * A *
                       (Jet2(0.03) + 0.13 * sin(ph + Jet2(0.9)) + 0.07 * sin(2.0 * ph - Jet2(0.3)));
    const Jet2 inv = -ankle_inv_ * A * sin(ph + Jet2(1.5));
    const std::vector<ElementaryRotation> chain = {
        {kZ, psi}, {kY, -hip_flex}, {kX, hip_add}, {kZ, hip_rot}};
    limb->right[2] = footSegment(chain, knee_flex, knee_var, knee_rot, dof_, dorsi, inv);
    MotionState r;
    kneeSegments(chain, knee_flex, knee_var, knee_rot, dof_, &r);
    limb->right[0] = r.seg1;
    limb->right[1] = r.seg2;
    limb->a_right_origin_G[0] = a_hip + leverAcceleration(limb->seg[0], right_hip_in_pelvis);
    limb->a_right_origin_G[1] =
        limb->a_right_origin_G[0] + leverAcceleration(r.seg1, Vec3(0.0, 0.0, -kThighLength));
    limb->a_right_origin_G[2] = limb->a_right_origin_G[1] + leverAcceleration(r.seg2, limb_distal_joint[2]);
    limb->has_right = true;
  }

  double cadenceSum() const {
    double s = 0.0;
    for (const auto& c : cadence_) s += c.height;
    return s;
  }
  static constexpr double kThighLength = 0.44;  // hip to knee [m]
  /// The limb's pelvis and ankle amplitudes [rad; ankle: a scale], drawn
  /// from their own stream so the two-segment motion stays as it was.
  void drawLimb(const MotionParams& p) {
    ParamDraw d(p, 104729ULL);
    pelvis_rot_ = d(2.0, 6.0) * kRadPerDeg;
    pelvis_obl_ = d(2.0, 6.0) * kRadPerDeg;
    pelvis_tilt_ = d(1.0, 3.0) * kRadPerDeg;
    ankle_amp_ = d(0.8, 1.2);
    ankle_inv_ = d(2.0, 6.0) * kRadPerDeg;
  }
  MotionParams p_;
  bool jog_ = false;
  double pelvis_rot_ = 0.0, pelvis_obl_ = 0.0, pelvis_tilt_ = 0.0, ankle_amp_ = 1.0, ankle_inv_ = 0.0;
  int dof_ = 3;
  double start_ = 0.0, heading0_ = 0.0, f0_ = 0.9, f_ref_ = 0.9;
  double stride_ = 1.4;                             // forward speed per stride frequency [m]
  double knee_var_ = 0.035, knee_rot_ = 0.10;       // amplitudes [rad]
  double knee_amp_ = 1.0, bounce_ = 0.02;           // knee flexion scale; bounce [m]
  double impact_acc_ = 0.0, impact_acc_width_ = 0;  // [m/s^2], [s]
  double impact_knee_ = 0.0, impact_knee_width_ = 0;  // [rad], [s]
  std::vector<Step> envelope_, heading_, cadence_;
};

// ---------------------------------------------------------------------------
// Chair rises: sitting (knee ~92 deg, thigh near horizontal) for 4-6 s, rising
// in 1.5-2.2 s, standing 3-4.5 s, sitting down in 1.8-2.5 s, repeated; the
// trial starts seated. The foot stays on the floor: the ankle is fixed, so the
// knee (joint centre) moves with the shank about it. While seated and
// standing, a little postural sway (under 1 deg). Segment 1 = thigh, 2 = shank.
class ChairMotion : public LimbMotion {
 public:
  explicit ChairMotion(const MotionParams& p) : p_(p), dof_(p.dof > 0 ? p.dof : 3) {
    sensor1_from_jc_seg1 = Vec3(0.0, 0.075, 0.20);
    sensor2_from_jc_seg2 = Vec3(0.02, 0.055, -0.14);
    ParamDraw u(p, 3571ULL);
    heading_ = u.always(0.0, 2.0 * kPi);
    sit_knee_ = u(88.0, 96.0) * kRadPerDeg;
    sit_hip_ = u(80.0, 90.0) * kRadPerDeg;
    shank_lean_ = u(10.0, 20.0) * kRadPerDeg;
    knee_var_ = u(1.0, 4.0) * kRadPerDeg;
    knee_rot_ = u(2.0, 8.0) * kRadPerDeg;
    double t = p.static_s;  // seated still start
    const double sp = 1.0 / p.speed;
    while (t < p.duration_s) {
      const double rise = u(1.5, 2.2) * sp, stand = u(3.0, 4.5) * sp, sit = u(1.8, 2.5) * sp;
      rises_.push_back({t, rise, 1.0});
      rises_.push_back({t + rise + stand, sit, -1.0});
      t += rise + stand + sit + u(4.0, 6.0) * sp;
    }
    drawLimb(p);
  }
  std::string name() const override { return "chair"; }

 private:
  MotionState evaluate(double tv, LimbState* limb) const override {
    const Jet2 t = Jet2::time(tv);
    Jet2 up(0.0), lean(0.0);  // standing fraction; the shank's forward lean
    for (const auto& s : rises_) {
      up += s.at(t);
      lean += bump((t - Jet2(s.t0)) / s.len);
    }
    // Postural sway after the still start.
    const Jet2 on = smoothstep((t - Jet2(p_.static_s)) / 1.0);
    const Jet2 sway = 0.012 * on * sin(2.0 * kPi * 0.23 * t) + 0.006 * on * sin(2.0 * kPi * 0.61 * t);
    const Jet2 hip_flex = sit_hip_ + (0.05 - sit_hip_) * up + 0.3 * lean + sway;
    const Jet2 shank = (sit_knee_ - sit_hip_) + (0.04 - (sit_knee_ - sit_hip_)) * up +
                       shank_lean_ * lean + 0.5 * sway;
    const Jet2 knee_flex = hip_flex + shank;  // the shank's pitch = knee - hip
    // Screw-home: internal rotation grows with flexion; a little varus sway.
    const Jet2 knee_rot = knee_rot_ * (knee_flex / sit_knee_);
    const Jet2 knee_var = knee_var_ * (Jet2(0.5) * lean + 10.0 * sway);
    const Jet2 heading = Jet2(heading_) + 0.5 * sway;
    std::vector<ElementaryRotation> chain = {{kZ, heading}, {kY, -hip_flex}};
    MotionState s;
    kneeSegments(std::move(chain), knee_flex, knee_var, knee_rot, dof_, &s);
    // The ankle is fixed: the knee is at R_seg2 (0, 0, L) from it.
    s.a_jc_G = leverAcceleration(s.seg2, Vec3(0.0, 0.0, kShankLength));
    if (limb) {
      // Pelvis: tilted back while seated, forward with the trunk's lean
      // while rising and sitting down (the lean's bump), a little obliquity
      // and rotation with it and the sway; its origin is the hip.
      const Jet2 tilt = pelvis_sit_tilt_ * (Jet2(1.0) - up) + pelvis_lean_ * lean + 0.3 * sway;
      limb->seg[0] = evalChain({{kZ, heading + pelvis_rot_ * lean},
                                {kY, tilt},
                                {kX, pelvis_obl_ * lean + 0.5 * sway}});
      // The foot stays flat on the floor (toe-out from the heading): still.
      limb->seg[3] = evalChain({{kZ, Jet2(heading_ + toe_out_)}});
      // The hip is the thigh's origin; the knee sits at limb_distal_joint[1].
      limb->a_origin_G[0] = limb->a_origin_G[1] =
          s.a_jc_G - leverAcceleration(s.seg1, limb_distal_joint[1]);
      limb->a_origin_G[3] = Vec3::Zero();
    }
    return s;
  }

  /// The limb's pelvis and foot, drawn from their own stream so the
  /// two-segment motion stays as it was.
  void drawLimb(const MotionParams& p) {
    ParamDraw d(p, 7877ULL);
    pelvis_sit_tilt_ = -d(5.0, 15.0) * kRadPerDeg;
    pelvis_lean_ = d(15.0, 30.0) * kRadPerDeg;
    pelvis_obl_ = d(-3.0, 3.0) * kRadPerDeg;
    pelvis_rot_ = d(-3.0, 3.0) * kRadPerDeg;
    toe_out_ = d(0.0, 15.0) * kRadPerDeg;
  }
  static constexpr double kShankLength = 0.42;  // knee to ankle [m]
  MotionParams p_;
  int dof_ = 3;
  double heading_ = 0.0, sit_knee_ = 1.6, sit_hip_ = 1.5, shank_lean_ = 0.26;
  double knee_var_ = 0.04, knee_rot_ = 0.09;
  double pelvis_sit_tilt_ = 0.0, pelvis_lean_ = 0.0, pelvis_obl_ = 0.0, pelvis_rot_ = 0.0,
         toe_out_ = 0.0;
  std::vector<Step> rises_;
};

// ---------------------------------------------------------------------------
// Ergometer cycling: the hip is fixed on the saddle, the crank turns at
// 55-85 rpm (speed 1: 70); thigh and shank swing in the sagittal plane with a
// little knee ab/adduction and rotation; the heading barely changes.
class CyclingMotion : public LimbMotion {
 public:
  explicit CyclingMotion(const MotionParams& p) : p_(p), dof_(p.dof > 0 ? p.dof : 3) {
    sensor1_from_jc_seg1 = Vec3(0.0, 0.075, 0.20);
    sensor2_from_jc_seg2 = Vec3(0.02, 0.055, -0.14);
    ParamDraw u(p, 6271ULL);
    heading_ = u.always(0.0, 2.0 * kPi);
    f_ = u(55.0, 85.0) / 60.0 * p.speed;
    hip_mean_ = u(40.0, 55.0) * kRadPerDeg;
    hip_amp_ = u(15.0, 22.0) * kRadPerDeg;
    knee_mean_ = u(70.0, 85.0) * kRadPerDeg;
    knee_amp_ = u(28.0, 36.0) * kRadPerDeg;
    knee_var_ = u(1.0, 4.0) * kRadPerDeg;
    knee_rot_ = u(2.0, 6.0) * kRadPerDeg;
    hip_add_ = u(1.0, 4.0) * kRadPerDeg;
    drawLimb(p);
  }
  std::string name() const override { return "cycling"; }

 private:
  MotionState evaluate(double tv, LimbState* limb) const override {
    const Jet2 t = Jet2::time(tv);
    const Jet2 tm = t - Jet2(p_.static_s);
    const Jet2 e = smoothstep(tm / 2.0);
    // The crank's rate ramps up over 2 s; pedalling starts from the pose at rest.
    const Jet2 phi = 2.0 * kPi * f_ * 2.0 * smoothstepIntegral(tm / 2.0);
    const Jet2 hip_flex = hip_mean_ + hip_amp_ * e * (sin(phi) + 0.08 * sin(2.0 * phi + Jet2(0.5)));
    const Jet2 knee_flex =
        knee_mean_ + knee_amp_ * e * (sin(phi - Jet2(0.45)) + 0.1 * sin(2.0 * phi));
    const Jet2 hip_add = hip_add_ * e * sin(phi + Jet2(1.2));
    const Jet2 knee_var = knee_var_ * e * sin(phi + Jet2(0.7));
    const Jet2 knee_rot = knee_rot_ * e * sin(phi - Jet2(1.0));
    const Jet2 heading = Jet2(heading_) + 0.01 * e * sin(0.31 * t);
    std::vector<ElementaryRotation> chain = {{kZ, heading}, {kY, -hip_flex}, {kX, hip_add}};
    MotionState s;
    if (limb) {
      // Pelvis: leaning forward on the saddle, rocking a little with each
      // pedal stroke (obliquity and rotation at the crank's rate); its origin,
      // the hip, stays put.
      limb->seg[0] = evalChain({{kZ, heading + pelvis_rot_ * e * sin(phi + Jet2(0.6))},
                                {kY, Jet2(pelvis_tilt_)},
                                {kX, pelvis_obl_ * e * sin(phi - Jet2(0.3))}});
      // Ankle: plantarflexed on the pedal, "ankling" over the stroke.
      const Jet2 dorsi = ankle_mean_ + ankle_amp_ * e * sin(phi + Jet2(2.2));
      const Jet2 inv = ankle_inv_ * e * sin(phi + Jet2(0.4));
      limb->seg[3] = footSegment(chain, knee_flex, knee_var, knee_rot, dof_, dorsi, inv);
    }
    kneeSegments(std::move(chain), knee_flex, knee_var, knee_rot, dof_, &s);
    s.a_jc_G = leverAcceleration(s.seg1, Vec3(0.0, 0.0, -kThighLength));
    if (limb) {
      limb->a_origin_G[0] = limb->a_origin_G[1] = Vec3::Zero();
      limb->a_origin_G[3] = s.a_jc_G + leverAcceleration(s.seg2, limb_distal_joint[2]);
    }
    return s;
  }

  /// The limb's pelvis and ankle, drawn from their own stream so the
  /// two-segment motion stays as it was.
  void drawLimb(const MotionParams& p) {
    ParamDraw d(p, 8081ULL);
    pelvis_tilt_ = d(15.0, 30.0) * kRadPerDeg;
    pelvis_obl_ = d(1.0, 3.0) * kRadPerDeg;
    pelvis_rot_ = d(1.0, 3.0) * kRadPerDeg;
    ankle_mean_ = -d(5.0, 20.0) * kRadPerDeg;
    ankle_amp_ = d(8.0, 15.0) * kRadPerDeg;
    ankle_inv_ = d(1.0, 4.0) * kRadPerDeg;
  }
  static constexpr double kThighLength = 0.44;
  MotionParams p_;
  int dof_ = 3;
  double heading_ = 0.0, f_ = 70.0 / 60.0, hip_mean_ = 0.8, hip_amp_ = 0.32;
  double knee_mean_ = 1.35, knee_amp_ = 0.56, knee_var_ = 0.04, knee_rot_ = 0.07, hip_add_ = 0.04;
  double pelvis_tilt_ = 0.0, pelvis_obl_ = 0.0, pelvis_rot_ = 0.0, ankle_mean_ = 0.0, ankle_amp_ = 0.0,
         ankle_inv_ = 0.0;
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
// Arm: a robot arm whose first link turns about a fixed base point in 3-D
// (yaw, pitch and roll, each a sine of 0.2-1 Hz at speed 1, drawn per seed),
// an elbow flexing 5-80 deg with ab/adduction and rotation. The base is a
// point of segment 1 that never moves: that sensor alone sees no
// horizontal acceleration of it, the joint centre swings sideways.
class ArmMotion : public Motion {
 public:
  explicit ArmMotion(const MotionParams& p) : p_(p), dof_(p.dof > 0 ? p.dof : 3) {
    sensor1_from_jc_seg1 = Vec3(0.03, 0.0, -0.16);  // on link 1, below the elbow
    sensor2_from_jc_seg2 = Vec3(0.03, 0.0, 0.18);   // on link 2, beyond the elbow
    ParamDraw u(p, 6007ULL);
    heading_ = u.always(-kPi, kPi);
    const double f = 2.0 * kPi * p.speed;
    for (Axis& a : axes_) a.omega = f * u(0.2, 1.0);
    axes_[0].amp = u(30.0, 60.0) * kRadPerDeg;  // yaw
    axes_[1].amp = u(20.0, 40.0) * kRadPerDeg;  // pitch
    axes_[2].amp = u(5.0, 15.0) * kRadPerDeg;   // roll
    axes_[3].amp = 37.5 * kRadPerDeg;            // elbow 5-80 deg
    axes_[4].amp = u(4.0, 10.0) * kRadPerDeg;   // ab/adduction
    axes_[5].amp = u(8.0, 20.0) * kRadPerDeg;   // rotation
    for (Axis& a : axes_) a.phase = u.always(-kPi, kPi);
    pitch0_ = u(10.0, 30.0) * kRadPerDeg;
    link1_ = u(0.25, 0.40);
  }
  std::string name() const override { return "arm"; }

  MotionState at(double tv) const override {
    const Jet2 t = Jet2::time(tv);
    const Jet2 tm = t - Jet2(p_.static_s);
    const Jet2 e = smoothstep(tm / 1.5);
    auto sine = [&](const Axis& a) {
      return e * a.amp * (sin(a.omega * tm + Jet2(a.phase)) - Jet2(std::sin(a.phase)));
    };
    std::vector<ElementaryRotation> chain = {{kZ, Jet2(heading_) + sine(axes_[0])},
                                             {kY, Jet2(pitch0_) + sine(axes_[1])},
                                             {kX, sine(axes_[2])}};
    MotionState s;
    s.seg1 = evalChain(chain);
    const Jet2 elbow0(42.5 * kRadPerDeg + axes_[3].amp * std::sin(axes_[3].phase));
    chain.push_back({kY, elbow0 + sine(axes_[3])});
    if (dof_ >= 2) chain.push_back({kX, sine(axes_[4])});
    if (dof_ >= 3) chain.push_back({kZ, sine(axes_[5])});
    s.seg2 = evalChain(chain);
    s.a_jc_G = leverAcceleration(s.seg1, Vec3(0.0, 0.0, link1_));
    return s;
  }

 private:
  struct Axis {
    double amp = 0.0, omega = 1.0, phase = 0.0;
  };
  MotionParams p_;
  int dof_ = 3;
  double heading_ = 0.0, pitch0_ = 0.3, link1_ = 0.32;
  Axis axes_[6];
};

// ---------------------------------------------------------------------------
// Pendulum: a double pendulum hanging from a fixed pivot, released after
// the still start and pushed again every 20-40 s; between pushes its swing
// decays (time constant 15-60 s). Both links swing in their two modes
// (0.5-0.8 Hz and 1.2-1.8 Hz at speed 1), the first with a small conical
// part (3-10 deg across the plane); the joint between them is a hinge
// (dof 2 and 3 add 1-3 deg of ab/adduction and rotation).
class PendulumMotion : public Motion {
 public:
  explicit PendulumMotion(const MotionParams& p) : p_(p), dof_(p.dof > 0 ? p.dof : 1) {
    sensor1_from_jc_seg1 = Vec3(0.03, 0.0, 0.15);   // on link 1, above the joint
    sensor2_from_jc_seg2 = Vec3(0.03, 0.0, -0.15);  // on link 2, below it
    ParamDraw u(p, 4241ULL);
    heading_ = u.always(-kPi, kPi);
    w1_ = 2.0 * kPi * p.speed * u(0.5, 0.8);
    w2_ = 2.0 * kPi * p.speed * u(1.2, 1.8);
    ph1_ = u.always(-kPi, kPi);
    ph2_ = u.always(-kPi, kPi);
    a1_ = u(15.0, 35.0) * kRadPerDeg;   // link 1, slow mode
    a2_ = u(3.0, 10.0) * kRadPerDeg;    // link 1, fast mode
    b1_ = u(1.2, 1.6);                  // the joint's share of each mode
    b2_ = -u(1.5, 2.5);
    cone_ = u(3.0, 10.0) * kRadPerDeg;
    var_ = u(1.0, 3.0) * kRadPerDeg;
    rot_ = u(1.0, 3.0) * kRadPerDeg;
    tau_ = u(15.0, 60.0);
    link1_ = u(0.25, 0.40);
    for (double t = p.static_s; t < p.duration_s; t += u(20.0, 40.0)) {
      pushes_.push_back({t, u(0.6, 1.0)});
    }
  }
  std::string name() const override { return "pendulum"; }

  MotionState at(double tv) const override {
    const Jet2 t = Jet2::time(tv);
    // The swing's amplitude: each push adds its share, which then decays.
    Jet2 amp(0.0);
    for (const Push& q : pushes_) {
      if (tv <= q.t0) break;
      const Jet2 since = t - Jet2(q.t0);
      amp += q.size * smoothstep(since / 1.0) * exp(-since / tau_);
    }
    const Jet2 m1 = amp * sin(w1_ * t + Jet2(ph1_)), m2 = amp * sin(w2_ * t + Jet2(ph2_));
    const Jet2 c1 = amp * cos(w1_ * t + Jet2(ph1_));
    std::vector<ElementaryRotation> chain = {
        {kZ, Jet2(heading_)}, {kY, a1_ * m1 + a2_ * m2}, {kX, cone_ * c1}};
    MotionState s;
    s.seg1 = evalChain(chain);
    chain.push_back({kY, b1_ * a1_ * m1 + b2_ * a2_ * m2});
    if (dof_ >= 2) chain.push_back({kX, var_ * m1});
    if (dof_ >= 3) chain.push_back({kZ, rot_ * c1});
    s.seg2 = evalChain(chain);
    // The pivot is fixed, link1_ above the joint centre.
    s.a_jc_G = leverAcceleration(s.seg1, Vec3(0.0, 0.0, link1_));
    return s;
  }

 private:
  struct Push {
    double t0, size;
  };
  MotionParams p_;
  int dof_ = 1;
  double heading_ = 0.0, w1_ = 4.0, w2_ = 9.0, ph1_ = 0.0, ph2_ = 0.0;
  double a1_ = 0.4, a2_ = 0.1, b1_ = 1.4, b2_ = -2.0, cone_ = 0.1, var_ = 0.03, rot_ = 0.03;
  double tau_ = 30.0, link1_ = 0.32;
  std::vector<Push> pushes_;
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

LimbState Motion::limbAt(double) const {
  requireLimb();
  throw std::logic_error("limbAt of a motion that claims a limb but does not override it");
}

void Motion::requireLimb() const {
  if (!hasLimb()) {
    throw InputError::badSetting(Setting::Motion, "motion '" + name() +
                                                      "' has no four-segment limb (use gait, jog, chair or cycling)");
  }
}

const std::vector<std::string>& motionNames() {
  static const std::vector<std::string> names = {"gait",  "jog", "chair",    "cycling",
                                                 "robot", "arm", "pendulum", "arbitrary"};
  return names;
}

std::unique_ptr<Motion> makeMotion(const std::string& name, const MotionParams& params) {
  if (name == "gait") return std::make_unique<GaitMotion>(params, false);
  if (name == "jog") return std::make_unique<GaitMotion>(params, true);
  if (name == "chair") return std::make_unique<ChairMotion>(params);
  if (name == "cycling") return std::make_unique<CyclingMotion>(params);
  if (name == "robot") return std::make_unique<RobotMotion>(params);
  if (name == "arm") return std::make_unique<ArmMotion>(params);
  if (name == "pendulum") return std::make_unique<PendulumMotion>(params);
  if (name == "arbitrary") return std::make_unique<ArbitraryMotion>(params);
  throw InputError::badSetting(Setting::Motion,
                               "unknown motion '" + name +
                                   "' (use gait, jog, chair, cycling, robot, arm, pendulum or arbitrary)");
}

}  // namespace jointkin::sim
