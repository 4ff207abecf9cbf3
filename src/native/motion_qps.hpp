// The QPs of the motion stage: leadthrough/motion/{motion_qp,relaxed_qp,braking_qp,redundancy_qp}.py,
// built into preallocated QPs exactly as the Python classes build them, solved by DaqpBackend.
#pragma once
#include <vector>

#include "qp.hpp"
#include "torque_rows.hpp"

namespace leadthrough {

// motion_qp.py constants
constexpr double kRegularization = 1e-6;
constexpr double kSpeedMargin = 1e-3;
constexpr int kTaskRows = 14;
constexpr double kCapDecelerationShare = 0.5;
constexpr double kCapReleaseWeight = 10.0;  // x Qv
// relaxed_qp.py
constexpr double kTrackingShare = 1e-8;
constexpr double kSlackTolerance = 1e-9;
// braking_qp.py
constexpr double kSoftRowWeight = 1e8;

// the fields of MotionConfig the motion QP reads
struct MotionQPConfig {
  double clik_kp, clik_kd, weight_position, weight_velocity, task_acceleration,
      task_angular_acceleration, v_max, w_max;
};

// TaskTarget (task_target.py), pointers to its (6,) arrays
struct TaskTargetView {
  const double *gamma, *error, *error_dot, *feedforward;
  bool rotational;
  double sigma, sigma_dot, sigma_ref, sigma_dot_ref;
};

// ReferenceKinematics (kinematics.py): J, Jdot (6, n) row-major, jdot_qd, twist (6,)
struct KinematicsView {
  const double *J, *Jdot, *jdot_qd, *twist;
};

// eq. (26), MotionQP of motion_qp.py
class MotionQP {
 public:
  MotionQP(int n, double dt, const MotionQPConfig& config, int max_obstacle_rows);
  void reset_warm_start() { has_warm_ = false; }
  // obstacle_A (m_obs, n) row-major, obstacle_b (m_obs,); m_obs = 0: none
  QP& build(const KinematicsView& kin, const double* qd, const double* u_lower, const double* u_upper,
            const TaskTargetView& task, const double* obstacle_A, const double* obstacle_b, int m_obs,
            double cap);
  const QPSolution& solve();
  // add the effort rows (torque_rows.hpp), evaluated at the references' position q_ref [rad]
  // (updated in place), to every build; nullptr: none
  void attach_torque_rows(TorqueRows* rows, const double* q_ref) {
    torque_rows = rows;
    torque_q_ = q_ref;
  }

  const int n;
  const double dt;
  const MotionQPConfig config;
  const int max_obstacle_rows;
  TorqueRows* torque_rows = nullptr;
  QP qp;
  double rhs[6];
  std::vector<double> J_next;  // (6, n) J + dt Jdot

 private:
  void speed_norm_rows(const double* twist);
  void task_cost_and_bounds(const TaskTargetView& task, bool has_task, const double* qd, double cap);
  void release_cap();
  double twist_limit_[6];
  // a's bounds this cycle without the cap; the cap's bound, nan if it did not narrow them
  double a_lower_ = 0.0, a_upper_ = 0.0, cap_target_ = 0.0;
  double pred_[6];
  const double* torque_q_ = nullptr;
  int torque_start_ = -1;  // the effort rows' first row this cycle (-1: none)
  DaqpBackend solver_;
  QPSolution sol_, warm_;
  bool has_warm_ = false;
};

// (26) with a slack on (26b), RelaxedMotionQP of relaxed_qp.py: two lexicographic solves
class RelaxedMotionQP {
 public:
  RelaxedMotionQP(int n, int max_rows);
  // the strict problem as built this cycle; returns the answer (second if OPTIMAL, else first)
  const QPSolution& solve(const QP& strict);
  double slack(const QPSolution& sol) const;
  const QPSolution& first() const { return first_; }
  const QPSolution& second() const { return second_; }
  bool solved_second = false;  // the second solve ran (the first was OPTIMAL)

  const int n;
  QP qp;
  // the relaxed QP as handed to each solve (for the recorder: qp holds only the second)
  QP first_qp;

 private:
  DaqpBackend solver_;
  QPSolution first_, second_;
  double slack_[6], band_[6];
};

// the braking fallback, BrakingQP of braking_qp.py
class BrakingQP {
 public:
  BrakingQP(int n, double dt, int max_obstacle_rows);
  // fills out (n) [rad/s^2]; returns the solver time [s]; attempts() QPs were solved
  double solve(const double* qd, const double* u_lower, const double* u_upper, const double* obstacle_A,
               const double* obstacle_b, int m_obs, double* out);
  int attempts = 0;
  const QP& attempt_qp(int k) const { return k == 0 ? hard_qp : qp; }
  const QPSolution& attempt_solution(int k) const { return k == 0 ? hard_ : soft_; }

  const int n;
  const double dt;
  QP qp;       // the last attempt's data
  QP hard_qp;  // the first attempt's (for the recorder)

 private:
  DaqpBackend solver_;
  QPSolution hard_, soft_;
};

// per-joint braking, brake_joints of braking_qp.py
void brake_joints(const double* qd, double dt, const double* u_lower, const double* u_upper, int n, double* out);

// eq. (27), RedundancyQP of redundancy_qp.py
class RedundancyQP {
 public:
  RedundancyQP(int n, double dt, int max_obstacle_rows);
  void set_rest_posture(const double* q_rest, double gain);  // q_rest nullptr: none
  void set_pull_scale(double scale);                          // clipped into [0, 1]
  void reset_warm_start() { has_warm_ = false; }
  const QPSolution& solve(const double* J_next, const double* q, const double* qd, const double* u0,
                          const double* u_lower, const double* u_upper, const double* obstacle_A,
                          const double* obstacle_b, int m_obs);

  const int n;
  QP qp;
  TorqueRows* torque_rows = nullptr;  // filled by the motion QP's build; kept while held
  std::vector<double> q_rest;
  bool has_rest = false;
  double rest_gain = 0.0;
  double pull_scale = 1.0;

 private:
  DaqpBackend solver_;
  QPSolution sol_, warm_;
  bool has_warm_ = false;
  std::vector<double> pull_;
};

}  // namespace leadthrough
