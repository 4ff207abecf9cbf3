// stage.py's MotionStage.step and .solve over the native blocks (see stage.hpp).
#include "stage.hpp"

#include <chrono>
#include <cmath>
#include <limits>

namespace leadthrough {

namespace {
double seconds_since(std::chrono::steady_clock::time_point t0, std::chrono::steady_clock::time_point t1) {
  return std::chrono::duration<double>(t1 - t0).count();
}
bool has_axis(const TaskTargetView& t) {  // TaskTarget.has_axis: gamma.any() (nan counts)
  for (int i = 0; i < 6; ++i)
    if (t.gamma[i] != 0.0) return true;
  return false;
}
}  // namespace

MotionStage::MotionStage(const StageBlocks& b, double a_max, double alpha_max)
    : blocks(b), n(b.references->n), task_acceleration(a_max), task_angular_acceleration(alpha_max), result(n),
      redundancy_b_(b.safety ? (std::size_t)b.safety->max_rows : 0, 0.0),
      motion_b_(b.safety ? (std::size_t)b.safety->max_rows : 0, 0.0) {
  result.min_distance = std::numeric_limits<double>::infinity();
}

const MotionResult& MotionStage::step(const TaskTargetView& target) {
  using clock = std::chrono::steady_clock;
  const auto start = clock::now();
  ReferenceIntegrator& refs = *blocks.references;
  const double *A = nullptr, *b = nullptr, *room = nullptr, *depth = nullptr;
  int m_obs = 0;
  if (blocks.safety != nullptr) {
    SafetyConstraints& s = *blocks.safety;
    m_obs = s.update(refs.q.data(), refs.qd.data());
    A = s.A.data();
    b = s.b.data();
    room = s.room.data();
    depth = s.depth.data();
    result.min_distance = s.min_distance;
    result.rows_ok = s.ok;
  } else {
    result.rows_ok = true;
  }
  JointAccelerationBounds& bounds = *blocks.bounds;
  bounds.update(refs.q.data(), refs.qd.data());
  const auto t1 = clock::now();
  solve(bounds.lower.data(), bounds.upper.data(), target, A, b, m_obs, room, depth);
  const auto t2 = clock::now();
  refs.step(result.u.data());
  blocks.kin->update(refs.q.data(), refs.qd.data());
  double* timing = result.timing;
  timing[0] = seconds_since(start, t1);
  timing[2] = result.redundancy_time;
  timing[1] = seconds_since(t1, t2) - result.redundancy_time;
  timing[3] = seconds_since(t2, clock::now());
  return result;
}

bool MotionStage::tolerant_rows(const double* b, const double* depth, int m_obs) {
  if (depth == nullptr || b == nullptr || m_obs <= 0) return false;
  double* motion = motion_b_.data();
  double* red = redundancy_b_.data();
  for (int r = 0; r < m_obs; ++r) {
    double t = 1.0 - depth[r] / kMotionRowDepth;
    if (t < 0.0) t = 0.0;
    if (t > 1.0) t = 1.0;
    t *= kMotionRowTolerance;
    double v = kRedundancyRowTolerance - depth[r];
    if (v < 0.0) v = 0.0;
    if (v > kRedundancyRowTolerance) v = kRedundancyRowTolerance;
    if (v < t) v = t;  // np.maximum (depth nan: both nan)
    motion[r] = t + b[r];
    red[r] = v + b[r];
  }
  return true;
}

const MotionResult& MotionStage::solve(const double* u_lower, const double* u_upper, const TaskTargetView& target,
                                       const double* obstacle_A, const double* obstacle_b, int m_obs,
                                       const double* room, const double* depth) {
  const ReferenceIntegrator& refs = *blocks.references;
  const ReferenceKinematics& kin = *blocks.kin;
  double cap = std::numeric_limits<double>::infinity();
  if (has_axis(target)) {
    const double a_max = target.rotational ? task_angular_acceleration : task_acceleration;
    const bool rows = room != nullptr;  // the rows shape the cap only with their room
    cap = blocks.cap->update(kin.J.data(), refs.q.data(), target.gamma, target.sigma, target.sigma_dot,
                             target.sigma_dot_ref, kCapDecelerationShare * a_max, rows ? m_obs : 0,
                             rows ? obstacle_A : nullptr, room);
  }
  MotionQP& qp = *blocks.qp;
  const KinematicsView kv{kin.J.data(), kin.Jdot.data(), kin.jdot_qd.data(), kin.twist.data()};
  const bool tolerant = tolerant_rows(obstacle_b, depth, m_obs);
  const double* motion_b = tolerant ? motion_b_.data() : obstacle_b;
  const QP& strict = qp.build(kv, refs.qd.data(), u_lower, u_upper, target, obstacle_A, motion_b, m_obs, cap);
  const QPSolution& sol = qp.solve();
  result.motion_time = sol.solve_time;
  result.slack = 0.0;
  double* u = result.u.data();
  if (sol.ok()) {
    result.status = MOTION_OPTIMAL;
    for (int j = 0; j < n; ++j) u[j] = sol.x[j];
    result.task_acceleration = sol.x[n];
  } else {
    RelaxedMotionQP& relaxed_qp = *blocks.relaxed;
    const QPSolution& relaxed = relaxed_qp.solve(strict);
    // the adapter's solve time: the answer's (the second solve's when it ran and succeeded)
    result.motion_time += relaxed.solve_time;
    if (relaxed.ok()) {
      for (int j = 0; j < n; ++j) u[j] = relaxed.x[j];
      result.task_acceleration = relaxed.x[n];
      result.slack = relaxed_qp.slack(relaxed);
      result.status = result.slack > kNumericalSlack ? MOTION_RELAXED : MOTION_OPTIMAL;
    } else {
      result.status = MOTION_BRAKING;
      result.motion_time += blocks.braking->solve(refs.qd.data(), u_lower, u_upper, obstacle_A, obstacle_b, m_obs, u);
      result.task_acceleration = 0.0;
      result.redundancy_ok = true;
      result.redundancy_time = 0.0;
      return result;
    }
  }
  if (blocks.redundancy != nullptr) {
    const double* red_b = tolerant ? redundancy_b_.data() : obstacle_b;
    const QPSolution& rsol = blocks.redundancy->solve(qp.J_next.data(), refs.q.data(), refs.qd.data(), u, u_lower,
                                                      u_upper, obstacle_A, red_b, m_obs);
    result.redundancy_time = rsol.solve_time;
    result.redundancy_ok = rsol.ok();
    if (rsol.ok())
      for (int j = 0; j < n; ++j) u[j] = rsol.x[j];
  } else {
    result.redundancy_ok = true;
    result.redundancy_time = 0.0;
  }
  return result;
}

}  // namespace leadthrough
