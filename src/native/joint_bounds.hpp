// Joint limits as bounds on the next step's joint accelerations, eq. (26c): the native twin of
// leadthrough/motion/joint_bounds.py (same names, same order of operations; that module's
// docstring is the specification). No allocation after construction.
#pragma once
#include <Eigen/Core>

namespace leadthrough {

class JointAccelerationBounds {
 public:
  JointAccelerationBounds(int n, const double* q_min, const double* q_max, const double* qd_max,
                          const double* qdd_max, double dt, double position_margin);
  void reset(const double* q);                       // a joint inside the margin band keeps its position
  void update(const double* q, const double* qd);    // fills lower, upper [rad/s^2]

  int n;
  double dt;
  Eigen::VectorXd q_min_inner, q_max_inner, q_lo, q_hi, qd_max, qdd_max, lower, upper;

 private:
  Eigen::VectorXd q_min_, q_max_;
};

}  // namespace leadthrough
