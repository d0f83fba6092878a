#include <random>

#include "jointkin/error.hpp"
#include "jointkin/math/euler.hpp"
#include "jointkin/math/quaternion.hpp"
#include "jointkin/model/integrate.hpp"
#include "test_util.hpp"

namespace jointkin {
namespace {

constexpr double kTol = 1e-12;

TEST(Quaternion, WxyzRoundTripKeepsScalarFirst) {
  const double wxyz[4] = {0.5, 0.5, -0.5, 0.5};
  const Quat q = quatFromWxyz(wxyz);
  EXPECT_EQ(q.w(), 0.5);
  EXPECT_EQ(q.y(), -0.5);
  const auto back = quatToWxyz(q);
  for (int i = 0; i < 4; ++i) EXPECT_EQ(back[i], wxyz[i]);
}

TEST(Quaternion, ExpLogInverse) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> U(-2.0, 2.0);
  for (int i = 0; i < 100; ++i) {
    const Vec3 v(U(rng), U(rng), U(rng));
    if (v.norm() >= kPi) continue;
    EXPECT_LT((quatLog(quatExp(v)) - v).norm(), 1e-10);
  }
  EXPECT_LT((quatLog(quatExp(Vec3(1e-10, 0, 0))) - Vec3(1e-10, 0, 0)).norm(), 1e-20);
}

TEST(Quaternion, ExpMatchesAngleAxis) {
  const Vec3 v(0.3, -0.2, 0.9);
  const Quat q = quatExp(v);
  const Quat ref(Eigen::AngleAxisd(v.norm(), v.normalized()));
  EXPECT_LT(rotationAngle(q, ref), 1e-12);
}

TEST(Quaternion, ExpSeriesMatchesSinCosToRounding) {
  // Below 0.2 rad quatExp sums a series instead of calling sin and cos: its
  // coefficients are checked against AngleAxis (sin, cos) on both sides of
  // the switch, coefficient by coefficient, to a few units in the last place
  // (a wrong fourth or fifth term shows as 1e-9 to 1e-12 at 0.2 rad).
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  double worst = 0.0;
  for (const double angle : {1e-4, 1e-3, 0.01, 0.05, 0.1, 0.15, 0.199, 0.19999999, 0.2, 0.21}) {
    for (int i = 0; i < 20; ++i) {
      const Vec3 axis = Vec3(U(rng), U(rng), U(rng)).normalized();
      const Quat q = quatExp(angle * axis);
      const Quat ref(Eigen::AngleAxisd(angle, axis));
      worst = std::max(worst, (q.coeffs() - ref.coeffs()).cwiseAbs().maxCoeff());
      EXPECT_NEAR(q.norm(), 1.0, 4e-16);
    }
  }
  EXPECT_LT(worst, 4e-16);
}

TEST(Quaternion, FrameConventionVAEqualsQABvB) {
  // q_AB maps B coordinates to A: a 90 deg turn about z takes x_B to y_A.
  const Quat q_AB = quatExp(Vec3(0, 0, kPi / 2));
  const Vec3 v_A = q_AB * Vec3::UnitX();
  EXPECT_NEAR(v_A.y(), 1.0, kTol);
}

TEST(Quaternion, PositiveWAndSignInvariantAngle) {
  const Quat q(-0.8, 0.6, 0.0, 0.0);
  EXPECT_GE(positiveW(q).w(), 0.0);
  EXPECT_NEAR(rotationAngle(q, positiveW(q)), 0.0, 1e-7);
}

TEST(Euler, RoundTripAllSequences) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> U(-1.4, 1.4);
  for (const char* name : {"xyz", "xzy", "yxz", "yzx", "zxy", "zyx"}) {
    const EulerSequence seq = EulerSequence::parse(name);
    EXPECT_EQ(seq.name(), name);
    for (int i = 0; i < 50; ++i) {
      const Vec3 a(U(rng) * 2, U(rng), U(rng) * 2);
      const Vec3 back = eulerFromRotation(rotationFromEuler(a, seq), seq);
      EXPECT_LT((back - a).norm(), 1e-9) << name;
    }
  }
}

TEST(Euler, CardanXyzIsRxRyRz) {
  const Vec3 a(0.1, 0.2, 0.3);
  const Mat3 R = Eigen::AngleAxisd(0.1, Vec3::UnitX()) * Eigen::AngleAxisd(0.2, Vec3::UnitY()) *
                 Eigen::AngleAxisd(0.3, Vec3::UnitZ()).toRotationMatrix();
  EXPECT_LT((eulerFromRotation(R) - a).norm(), kTol);
}

TEST(Euler, UnknownSequenceIsInputError) {
  EXPECT_THROW(EulerSequence::parse("xxz"), InputError);
  EXPECT_THROW(EulerSequence::parse("abc"), InputError);
}

TEST(Integrate, ConstantRateIsExact) {
  const double dt = 0.01;
  Eigen::Matrix3Xd gyr(3, 101);
  for (int k = 0; k <= 100; ++k) gyr.col(k) = Vec3(0.3, -0.2, 0.5);
  const auto q = integrateGyro(gyr, dt, Quat::Identity());
  EXPECT_LT(rotationAngle(q.back(), quatExp(Vec3(0.3, -0.2, 0.5))), 1e-12);
}

}  // namespace
}  // namespace jointkin
