// Kinematics at the references, computed once per cycle: the native twin of
// leadthrough/motion/kinematics.py (same names, same quantities; that module's docstring is the
// specification). Outputs are row-major, numpy's layout, so the adapters' arrays are views.
// No allocation after construction.
#pragma once
#include <vector>

#include "robot.hpp"

namespace leadthrough {

using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

class ReferenceKinematics {
 public:
  // points_local (E, 3) [m]: capsule end points in their parent joint's frame, point_joint (E,):
  // that joint, support (E, n): 1 for the joints that move the point (row-major, as numpy's)
  ReferenceKinematics(const Robot& robot, int tcp_frame, int points, const double* points_local,
                      const int* point_joint, const double* support);
  void update(const double* q, const double* qd);

  int n, points;
  // after update(), base-frame aligned
  Eigen::Vector3d position;
  Eigen::Matrix<double, 3, 3, Eigen::RowMajor> rotation;
  RowMat J, Jdot;                           // (6, n)
  Eigen::Matrix<double, 6, 1> jdot_qd, twist;
  RowMat segments, segment_jacobians;      // (E, 3) and (E, 3 n): (k, 2, 3), (k, 2, 3, n)
  Vec q, qd;                               // the state of the last update

 private:
  void update_capsules();
  const Robot& robot_;
  pinocchio::Data data_;
  int tcp_;
  Vec cfg_;
  Mat6X J_, dJ_;
  RowMat local_, support_;
  std::vector<int> joint_;
};

}  // namespace leadthrough
