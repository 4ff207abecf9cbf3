// The fastest speed along the task axis the joints can follow: the native twin of
// leadthrough/motion/axis_speed_cap.py (same names, same order; that module's docstring is the
// specification). The Cholesky solves are Eigen's LLT where the Python block calls LAPACK's
// dposv. No allocation after construction (the obstacle rows are streamed, never copied).
#pragma once
#include <Eigen/Cholesky>
#include <Eigen/Core>

namespace leadthrough {

constexpr double AXIS_SPEED_SHARE = 0.5;   // of each joint's velocity / braking room
constexpr double ROW_ROOM = 0.002;         // [m] rows with less room shape the joint motion
constexpr double ROW_DAMPING = 1e-8;       // regularisation of the constrained joint motion
constexpr double ROW_CONFLICT = 0.1;       // relative residual above which the rows block the axis
constexpr double ROW_HOLDABLE = 1e-6;      // |N a^T|^2 / |a|^2 below which the null space cannot hold a row
constexpr double ROW_SHARE = 0.9;          // of a row's binding speed along the joint motion the axis may use
constexpr double BRAKING_SHARE = 0.8;      // of the deceleration the cap may ask that its stops assume

class AxisSpeedCap {
 public:
  // braking_time [s]: T_s of the obstacle rows (axis_speed_cap.py)
  AxisSpeedCap(int n, const double* q_min, const double* q_max, const double* qd_max, const double* qdd_max, double dt,
               double braking_time = 0.2);
  void reset() { has_last_w_ = false; }
  // J (6, n) and rows_A (rows, n) row-major; rows_A, rows_room may be null (rows = 0)
  double update(const double* J, const double* q, const double* gamma, double sigma, double sigma_dot,
                double sigma_dot_ref, double deceleration, int rows, const double* rows_A, const double* rows_room);

  int n;
  double dt, braking_time;
  Eigen::VectorXd q_min, q_max;

 private:
  using RowMat6X = Eigen::Matrix<double, 6, Eigen::Dynamic, Eigen::RowMajor>;
  double joint_cap(const Eigen::VectorXd& w, const double* q, double direction, double deceleration);
  double row_holds(const Eigen::Map<const RowMat6X>& J, const Eigen::VectorXd& w, const double* q, double direction,
                   double deceleration, int rows, const double* rows_A, const double* rows_room, double limit);
  double constrained_motion(const Eigen::Map<const RowMat6X>& J, const Eigen::Matrix<double, 6, 1>& gamma,
                            const Eigen::VectorXd& w, int rows, const double* rows_A, const double* rows_room,
                            double sign, double speed);
  Eigen::VectorXd qd_share_, qdd_share_, step_margin_, w_, last_w_, dw_, absw_, cap_, room_, decel_, rhs_, x_, w_held_, c_, k_row_, h_row_;
  Eigen::Matrix<double, 6, 6> JJt_;
  Eigen::Matrix<double, 6, 1> x6_, residual_, ja6_;
  Eigen::LLT<Eigen::Matrix<double, 6, 6>> llt6_;
  Eigen::MatrixXd normal_;
  Eigen::LLT<Eigen::MatrixXd> llt_;
  double last_sigma_ = 0.0;
  bool has_last_w_ = false, has_held_ = false;
};

}  // namespace leadthrough
