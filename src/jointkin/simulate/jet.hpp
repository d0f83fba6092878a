// jointkin: second-order forward-mode differentiation for the simulator.
//
// A Jet2 carries a signal's value and its first and second time derivatives,
// so angles and positions written as ordinary expressions of time come with
// exact angular rates and accelerations (no finite differences anywhere in
// the simulator).
#pragma once

#include <cmath>

namespace jointkin::sim {

struct Jet2 {
  double v = 0.0;   ///< value
  double d = 0.0;   ///< first time derivative
  double dd = 0.0;  ///< second time derivative

  constexpr Jet2() = default;
  constexpr Jet2(double value, double d1 = 0.0, double d2 = 0.0) : v(value), d(d1), dd(d2) {}

  /// The time variable itself: t, dt/dt = 1.
  static constexpr Jet2 time(double t) { return Jet2(t, 1.0, 0.0); }
};

inline Jet2 operator+(Jet2 a, Jet2 b) { return {a.v + b.v, a.d + b.d, a.dd + b.dd}; }
inline Jet2 operator-(Jet2 a, Jet2 b) { return {a.v - b.v, a.d - b.d, a.dd - b.dd}; }
inline Jet2 operator-(Jet2 a) { return {-a.v, -a.d, -a.dd}; }
inline Jet2 operator*(Jet2 a, Jet2 b) {
  return {a.v * b.v, a.d * b.v + a.v * b.d, a.dd * b.v + 2.0 * a.d * b.d + a.v * b.dd};
}
inline Jet2 operator*(double s, Jet2 a) { return {s * a.v, s * a.d, s * a.dd}; }
inline Jet2 operator*(Jet2 a, double s) { return s * a; }
inline Jet2 operator/(Jet2 a, double s) { return (1.0 / s) * a; }
inline Jet2& operator+=(Jet2& a, Jet2 b) { return a = a + b; }

inline Jet2 sin(Jet2 a) {
  const double s = std::sin(a.v), c = std::cos(a.v);
  return {s, c * a.d, -s * a.d * a.d + c * a.dd};
}
inline Jet2 cos(Jet2 a) {
  const double s = std::sin(a.v), c = std::cos(a.v);
  return {c, -s * a.d, -c * a.d * a.d - s * a.dd};
}

inline Jet2 exp(Jet2 a) {
  const double e = std::exp(a.v);
  return {e, e * a.d, e * (a.dd + a.d * a.d)};
}

/// Quintic smooth step 6x^5 - 15x^4 + 10x^3 on [0, 1], 0 before, 1 after:
/// continuous up to the second derivative, so accelerations have no jumps.
inline Jet2 smoothstep(Jet2 x) {
  if (x.v <= 0.0) return {0.0};
  if (x.v >= 1.0) return {1.0};
  return x * x * x * (10.0 + x * (-15.0 + 6.0 * x));
}

/// The integral of smoothstep from 0 to x: x^6 - 3x^5 + 2.5x^4 on [0, 1],
/// then 0.5 + (x - 1). A rate that ramps smoothly from 0 to 1.
inline Jet2 smoothstepIntegral(Jet2 x) {
  if (x.v <= 0.0) return {0.0};
  if (x.v >= 1.0) return x + Jet2(-0.5);
  return x * x * x * x * (2.5 + x * (-3.0 + x));
}

}  // namespace jointkin::sim
