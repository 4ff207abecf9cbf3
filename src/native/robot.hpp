// The robot model of the native core: a Pinocchio model rebuilt from the Python RobotModel's
// joints, placements, inertias, armature, gravity and frames (leadthrough/robot/native.py), so
// both back ends evaluate the same numbers with the same algorithms.
#pragma once
#include <string>
#include <vector>

#include <Eigen/Core>
#include <cmath>
// the algorithm headers bring Model, Data and the joints (Pinocchio 3 and 4 alike)
#include <pinocchio/algorithm/crba.hpp>

namespace leadthrough {

using Vec = Eigen::VectorXd;
using Mat = Eigen::MatrixXd;
using Mat6X = Eigen::Matrix<double, 6, Eigen::Dynamic>;
// The algorithms' vector arguments are passed as this type: it is the one libpinocchio_default
// instantiates them for (CMakeLists.txt), so no translation unit compiles them again
using PinArg = Eigen::Ref<const Eigen::VectorXd>;

struct Robot {
  pinocchio::Model model;
  int n = 0;                        // degrees of freedom (nv)
  std::vector<int> idx_q, idx_v;    // per joint (1..njoints-1)
  std::vector<bool> continuous;     // (cos, sin) coordinates

  // One joint: its Pinocchio short name (JointModelRZ, JointModelRevoluteUnaligned, ...),
  // unit axis (unaligned joints), parent joint, placement in the parent (4x4), inertia
  // (mass, lever (3), rotational inertia at the centre of mass (3x3)).
  void add_joint(const std::string& type, const Eigen::Vector3d& axis, int parent,
                 const Eigen::Matrix4d& placement, double mass, const Eigen::Vector3d& lever,
                 const Eigen::Matrix3d& inertia, const std::string& name);
  int add_frame(const std::string& name, int parent_joint, const Eigen::Matrix4d& placement);
  void finish(const Vec& armature, const Eigen::Vector3d& gravity);
  // Pinocchio's configuration vector of joint coordinates q (size n) into cfg (size nq)
  template <class Q> void configuration(const Q& q, Vec& cfg) const {
    for (std::size_t j = 0; j < idx_q.size(); ++j) {
      const double a = q[idx_v[j]];
      if (continuous[j]) {
        cfg[idx_q[j]] = std::cos(a);
        cfg[idx_q[j] + 1] = std::sin(a);
      } else {
        cfg[idx_q[j]] = a;
      }
    }
  }
};

}  // namespace leadthrough
