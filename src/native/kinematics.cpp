// The Pinocchio pass of the reference kinematics (kinematics.hpp).
#include "kinematics.hpp"

#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>

namespace leadthrough {

namespace pin = pinocchio;

ReferenceKinematics::ReferenceKinematics(const Robot& robot, int tcp_frame, int points_, const double* points_local,
                                         const int* point_joint, const double* support)
    : n(robot.n), points(points_), robot_(robot), data_(robot.model), tcp_(tcp_frame) {
  position.setZero();
  rotation.setIdentity();
  J.setZero(6, n);
  Jdot.setZero(6, n);
  jdot_qd.setZero();
  twist.setZero();
  segments.setZero(points, 3);
  segment_jacobians.setZero(points, 3 * n);
  q.setZero(n);
  qd.setZero(n);
  cfg_.setZero(robot.model.nq);
  J_.setZero(6, n);    // getFrameJacobian* write only the columns of the supporting joints
  dJ_.setZero(6, n);
  local_ = Eigen::Map<const RowMat>(points_local, points, 3);
  support_ = Eigen::Map<const RowMat>(support, points, n);
  joint_.assign(point_joint, point_joint + points);
}

void ReferenceKinematics::update(const double* q_, const double* qd_) {
  const pin::Model& model = robot_.model;
  q = Eigen::Map<const Vec>(q_, n);
  qd = Eigen::Map<const Vec>(qd_, n);
  robot_.configuration(q, cfg_);
  pin::computeJointJacobiansTimeVariation(model, data_, PinArg(cfg_), PinArg(qd));
  pin::updateFramePlacement(model, data_, pin::FrameIndex(tcp_));
  const pin::SE3& placement = data_.oMf[tcp_];
  position = placement.translation();
  rotation = placement.rotation();
  pin::getFrameJacobian(model, data_, pin::FrameIndex(tcp_), pin::LOCAL_WORLD_ALIGNED, J_);
  pin::getFrameJacobianTimeVariation(model, data_, pin::FrameIndex(tcp_), pin::LOCAL_WORLD_ALIGNED, dJ_);
  J = J_;
  Jdot = dJ_;
  twist.noalias() = J_ * qd;
  jdot_qd.noalias() = dJ_ * qd;   // d/dt (J qd) at qdd = 0
  if (points) update_capsules();
}

void ReferenceKinematics::update_capsules() {
  // p = R_j a + t_j;  J_p = J_v - [p]x J_w with (J_v, J_w) the world-frame columns (data.J)
  const auto& Jw = data_.J;
  for (int e = 0; e < points; ++e) {
    const pin::SE3& T = data_.oMi[joint_[e]];
    const Eigen::Vector3d p = T.rotation() * local_.row(e).transpose() + T.translation();
    segments.row(e) = p.transpose();
    double* out = segment_jacobians.row(e).data();
    for (int c = 0; c < n; ++c) {
      const double s = support_(e, c);
      const double w0 = Jw(3, c), w1 = Jw(4, c), w2 = Jw(5, c);
      out[c] = (Jw(0, c) - (-p[2] * w1 + p[1] * w2)) * s;
      out[n + c] = (Jw(1, c) - (p[2] * w0 - p[0] * w2)) * s;
      out[2 * n + c] = (Jw(2, c) - (-p[1] * w0 + p[0] * w1)) * s;
    }
  }
}

}  // namespace leadthrough
