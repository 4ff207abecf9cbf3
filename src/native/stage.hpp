// The motion stage of Fig. 2 in one native call: the twin of leadthrough/motion/stage.py
// (MotionStage.step and .solve, same names and order; that module's docstring is the
// specification):
//
//   kinematics at (q_ref, qd_ref) -> obstacle rows (26f) and joint bounds (26c)
//     -> axis speed cap -> motion QP (26) [-> relaxed (26) -> braking] -> redundancy QP (27)
//     -> references (28), (29) -> kinematics at the new references
//
// It composes the blocks the Python adapters already own (kinematics.hpp, safety_rows.hpp,
// joint_bounds.hpp, axis_speed_cap.hpp, motion_qps.hpp, references.hpp): the same objects, so
// reset, resync and the warm starts done through the adapters act on this stage too. The
// result lives in preallocated storage. No allocation after construction.
#pragma once
#include <vector>

#include "axis_speed_cap.hpp"
#include "joint_bounds.hpp"
#include "kinematics.hpp"
#include "motion_qps.hpp"
#include "references.hpp"
#include "safety_rows.hpp"

namespace leadthrough {

// stage.py: REDUNDANCY_ROW_TOLERANCE [m], relaxed_qp.py: NUMERICAL_SLACK [m/s^2, rad/s^2]
constexpr double kRedundancyRowTolerance = 2e-5;
constexpr double kMotionRowTolerance = 1e-5;
constexpr double kMotionRowDepth = 1e-4;
constexpr double kNumericalSlack = 1e-4;

// MotionStatus of stage.py (higher is worse)
enum MotionStatus : int { MOTION_OPTIMAL = 0, MOTION_RELAXED = 1, MOTION_BRAKING = 2 };

// MotionResult of stage.py
struct MotionResult {
  explicit MotionResult(int n) : u(n, 0.0) {}
  std::vector<double> u;           // [rad/s^2] joint accelerations of the step
  double task_acceleration = 0.0;  // a of (26b) [m/s^2 or rad/s^2]
  int status = MOTION_OPTIMAL;
  double slack = 0.0;              // norm of the (26b) slack when RELAXED
  bool redundancy_ok = true, rows_ok = true;
  double min_distance;             // [m] smallest link-obstacle distance (inf: none)
  double motion_time = 0.0, redundancy_time = 0.0;  // [s] solver time of the QPs
  double timing[4] = {0.0, 0.0, 0.0, 0.0};  // [s] constraints, motion QP, redundancy QP, references
};

// The storage of one TaskTarget (task_target.py): the Python NativeTaskTarget's arrays are
// views of these, so the target reaches step() with no copy.
struct TaskBuffer {
  double gamma[6] = {}, error[6] = {}, error_dot[6] = {}, feedforward[6] = {};
  // rotational (0 or 1), sigma, sigma_dot, sigma_ref, sigma_dot_ref
  double scalars[5] = {};
  TaskTargetView view() const {
    return {gamma, error, error_dot, feedforward, scalars[0] != 0.0, scalars[1], scalars[2], scalars[3], scalars[4]};
  }
};

// the blocks of one arm, owned by the Python adapters; safety and redundancy may be null
struct StageBlocks {
  ReferenceKinematics* kin;
  SafetyConstraints* safety;
  JointAccelerationBounds* bounds;
  AxisSpeedCap* cap;
  MotionQP* qp;
  RelaxedMotionQP* relaxed;
  BrakingQP* braking;
  RedundancyQP* redundancy;
  ReferenceIntegrator* references;
};

class MotionStage {
 public:
  MotionStage(const StageBlocks& blocks, double task_acceleration, double task_angular_acceleration);
  // one cycle: solve for the task at the current references, integrate them (28), (29) and
  // update the kinematics there
  const MotionResult& step(const TaskTargetView& target);
  // the QP sequence at the current references: strict, relaxed, braking; then (27).
  // u_lower, u_upper (n) [rad/s^2]; obstacle_A (m_obs, n), obstacle_b, room, depth (m_obs) [m]
  // (room, depth may be null: no axis-cap rows, no row tolerance in (27))
  const MotionResult& solve(const double* u_lower, const double* u_upper, const TaskTargetView& target,
                            const double* obstacle_A, const double* obstacle_b, int m_obs, const double* room,
                            const double* depth);

  const StageBlocks blocks;
  const int n;
  const double task_acceleration, task_angular_acceleration;  // [m/s^2], [rad/s^2] (the cap's deceleration)
  MotionResult result;
  TaskBuffer target;  // the adapter's target (NativeTaskTarget)

 private:
  // _tolerant_rows: the rows' right sides for (26) and (27) in motion_b_, redundancy_b_ (nan kept);
  // false (use b itself for both) without rows or depths
  bool tolerant_rows(const double* b, const double* depth, int m_obs);
  std::vector<double> redundancy_b_, motion_b_;  // (max_rows) [m]
};

}  // namespace leadthrough
