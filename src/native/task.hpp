// The Cartesian task of the motion QP (eq. 26b): the native twin of leadthrough/motion/task.py
// (AxisTask, fill_pose_task; that module's docstring is the specification). The target's
// arrays are the Python TaskTarget's (motion/task_target.py), written in place; its scalars
// are set by the adapter (motion/native.py). No allocation.
#pragma once
#include <Eigen/Core>

namespace leadthrough {

// the arrays of one TaskTarget, (6,) each
struct TaskArrays {
  double *gamma, *error, *error_dot, *feedforward;
};

class AxisTask {
 public:
  AxisTask();
  void start(const double* p0, const double* R0, int axis, bool rotational);   // R0 row-major (3, 3)
  void hold(const double* p, const double* R);
  // at the kinematics (position (3,), rotation (3, 3) row-major, twist (6,)) of the references
  void fill(const double* position, const double* rotation, const double* twist, const TaskArrays& target,
            double sigma, double sigma_dot) const;

  Eigen::Vector3d p0 = Eigen::Vector3d::Zero();
  Eigen::Matrix<double, 3, 3, Eigen::RowMajor> R0 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>::Identity();
  int axis = 0;
  bool rotational = false, active = false;
};

// plain mode: track the full pose reference (p_ref, R_ref), twist_ref and accel_ref
void fill_pose_task(const double* position, const double* rotation, const double* twist, const TaskArrays& target,
                    const double* p_ref, const double* R_ref, const double* twist_ref, const double* accel_ref);

}  // namespace leadthrough
