// jointkin: orientation, body angular rate and body angular acceleration of a
// chain of elementary rotations R = R_1(a_1) R_2(a_2) ... R_n(a_n), each about
// a fixed unit axis u_k by an angle a_k(t) given as a Jet2.
//
// With M_k = R_{k+1} ... R_n and v_k = M_k^T u_k (body frame):
//   omega     = sum_k  a_k' v_k
//   omega_dot = sum_k (a_k'' v_k - a_k' (omega_{M_k} x v_k)),
// where omega_{M_k} = sum_{j>k} a_j' v_j is the body rate of the tail M_k
// (from d(M^T)/dt = -[omega_M x] M^T). Evaluated from the tail, O(n).
#pragma once

#include <vector>

#include "jointkin/math/quaternion.hpp"
#include "jointkin/simulate/jet.hpp"

namespace jointkin::sim {

struct ElementaryRotation {
  Vec3 axis;   ///< unit axis in the frame before this rotation
  Jet2 angle;  ///< [rad] with its time derivatives
};

struct ChainKinematics {
  Mat3 R = Mat3::Identity();  ///< R_G_body
  Vec3 w = Vec3::Zero();      ///< body angular rate, body frame [rad/s]
  Vec3 dw = Vec3::Zero();     ///< body angular acceleration, body frame [rad/s^2]
};

inline ChainKinematics evalChain(const std::vector<ElementaryRotation>& chain) {
  ChainKinematics out;
  Mat3 M = Mat3::Identity();
  Vec3 w_tail = Vec3::Zero();
  Vec3 dw = Vec3::Zero();
  for (auto it = chain.rbegin(); it != chain.rend(); ++it) {
    const Vec3 v = M.transpose() * it->axis;
    dw += it->angle.dd * v - it->angle.d * w_tail.cross(v);
    w_tail += it->angle.d * v;
    M = Eigen::AngleAxisd(it->angle.v, it->axis).toRotationMatrix() * M;
  }
  out.R = M;
  out.w = w_tail;
  out.dw = dw;
  return out;
}

}  // namespace jointkin::sim
