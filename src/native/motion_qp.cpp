// motion_qp.py: eq. (26) built in place, line by line as MotionQP.build does.
#include <cmath>
#include <limits>
#include <utility>

#include "motion_qps.hpp"
#include "python_rules.hpp"

namespace leadthrough {

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();
}  // namespace

MotionQP::MotionQP(int n_, double dt_, const MotionQPConfig& config_, int max_obstacle_rows_)
    : n(n_), dt(dt_), config(config_), max_obstacle_rows(max_obstacle_rows_),
      qp(n_ + 1, kTaskRows + max_obstacle_rows_ + n_), rhs{}, J_next(6 * (std::size_t)n_, 0.0), pred_{},
      solver_(n_ + 1, kTaskRows + max_obstacle_rows_ + n_), sol_(n_ + 1, kTaskRows + max_obstacle_rows_ + n_),
      warm_(n_ + 1, kTaskRows + max_obstacle_rows_ + n_) {
  for (int i = 0; i < 3; ++i) {
    twist_limit_[i] = config.v_max * (1.0 - kSpeedMargin);
    twist_limit_[3 + i] = config.w_max * (1.0 - kSpeedMargin);
  }
  const int nv = n + 1;
  for (int i = 0; i < n; ++i) qp.H[(std::size_t)i * nv + i] = 2.0 * kRegularization;
}

QP& MotionQP::build(const KinematicsView& kin, const double* qd, const double* u_lower, const double* u_upper,
                    const TaskTargetView& task, const double* obstacle_A, const double* obstacle_b, int m_obs,
                    double cap) {
  const int nv = n + 1;
  const double* gamma = task.gamma;
  bool has_task = false;
  for (int i = 0; i < 6; ++i) has_task = has_task || gamma[i] != 0.0;
  // CLIK right-hand side of (26b): P (Kd edot + Kp e) + ff - Jdot qd, P = I - Gamma Gamma^T
  for (int i = 0; i < 6; ++i) {
    rhs[i] = task.error[i] * config.clik_kp;
    rhs[i] += task.error_dot[i] * config.clik_kd;
  }
  if (has_task) {
    double along = 0.0;
    for (int i = 0; i < 6; ++i) along += gamma[i] * rhs[i];
    for (int i = 0; i < 6; ++i) rhs[i] -= gamma[i] * along;
  }
  for (int i = 0; i < 6; ++i) {
    rhs[i] += task.feedforward[i];
    rhs[i] -= kin.jdot_qd[i];
  }
  for (std::size_t k = 0; k < J_next.size(); ++k) {
    J_next[k] = kin.Jdot[k] * dt;
    J_next[k] += kin.J[k];
  }
  TorqueRows* torque = torque_rows;
  const int m_torque = torque != nullptr && torque->update(torque_q_, qd, u_lower, u_upper) ? n : 0;
  if (torque != nullptr && m_torque == 0) torque->held = false;
  qp.set_rows(kTaskRows + m_obs + m_torque);
  double* lower = qp.lower();
  double* upper = qp.upper();
  for (int r = 0; r < 6; ++r) {
    double* a = qp.a(r);
    for (int j = 0; j < n; ++j) a[j] = J_next[(std::size_t)r * n + j];
    a[n] = -gamma[r];
    lower[r] = rhs[r];
    upper[r] = rhs[r];
  }
  // (26d) on every twist component: J qd + dt (Jdot qd + J u) within the limits
  for (int r = 0; r < 6; ++r) {
    double* a = qp.a(6 + r);
    for (int j = 0; j < n; ++j) a[j] = J_next[(std::size_t)r * n + j] * dt;
    a[n] = 0.0;
    pred_[r] = kin.jdot_qd[r] * dt;
    pred_[r] += kin.twist[r];
    lower[6 + r] = -twist_limit_[r] - pred_[r];
    upper[6 + r] = twist_limit_[r] - pred_[r];
  }
  speed_norm_rows(kin.twist);
  if (m_obs) {
    for (int r = 0; r < m_obs; ++r) {
      double* a = qp.a(kTaskRows + r);
      for (int j = 0; j < n; ++j) a[j] = obstacle_A[(std::size_t)r * n + j];
      a[n] = 0.0;
      lower[kTaskRows + r] = -kInf;
      upper[kTaskRows + r] = obstacle_b[r];
    }
  }
  torque_start_ = -1;
  if (m_torque) {
    const int start = torque_start_ = kTaskRows + m_obs;
    for (int r = 0; r < n; ++r) {
      double* a = qp.a(start + r);
      for (int j = 0; j < n; ++j) a[j] = torque->A[(std::size_t)r * n + j];
      a[n] = 0.0;
      lower[start + r] = torque->lower[r];
      upper[start + r] = torque->upper[r];
    }
  }
  for (int j = 0; j < n; ++j) {
    qp.x_lower()[j] = u_lower[j];
    qp.x_upper()[j] = u_upper[j];
  }
  (void)nv;
  task_cost_and_bounds(task, has_task, qd, cap);
  return qp;
}

const QPSolution& MotionQP::solve() {
  solver_.solve(qp, has_warm_ ? &warm_ : nullptr, sol_);
  const int start = torque_start_;
  if (start >= 0) {
    torque_rows->held = sol_.ok();
    if (!sol_.ok()) {  // the effort rows are a "should": (26) again without them
      for (int r = start; r < qp.m; ++r) {
        qp.lower()[r] = -kInf;
        qp.upper()[r] = kInf;
      }
      solver_.solve(qp, nullptr, sol_);
    }
  }
  if (!sol_.ok() && !std::isnan(cap_target_)) {
    release_cap();
    solver_.solve(qp, nullptr, sol_);
  }
  if (sol_.ok()) {
    std::swap(sol_, warm_);
    has_warm_ = true;
    return warm_;
  }
  has_warm_ = false;
  return sol_;
}

void MotionQP::release_cap() {
  // _release_cap: a within its bounds without the cap, pulled to the cap's bound
  const int nv = n + 1;
  qp.x_lower()[n] = a_lower_;
  qp.x_upper()[n] = a_upper_;
  const double weight = 2.0 * kCapReleaseWeight * config.weight_velocity;
  qp.H[(std::size_t)n * nv + n] += weight;
  qp.g[n] -= weight * cap_target_;
}

void MotionQP::speed_norm_rows(const double* twist) {
  // rows 12, 13: d . (predicted twist) <= limit, d the current direction (or none)
  for (int k = 0; k < 2; ++k) {
    const int row = 12 + k, start = 3 * k;
    const double limit = twist_limit_[start];
    double* a = qp.a(row);
    const double x = twist[start], y = twist[start + 1], z = twist[start + 2];
    const double speed = std::sqrt(x * x + y * y + z * z);
    if (speed < 1e-9) {
      for (int j = 0; j <= n; ++j) a[j] = 0.0;
      qp.upper()[row] = 1.0;
      continue;
    }
    const double d[3] = {x / speed, y / speed, z / speed};
    for (int j = 0; j < n; ++j) {
      double s = 0.0;
      for (int i = 0; i < 3; ++i) s += d[i] * qp.a(6 + start + i)[j];
      a[j] = s;
    }
    a[n] = 0.0;
    const double px = pred_[start], py = pred_[start + 1], pz = pred_[start + 2];
    qp.upper()[row] = limit - (d[0] * px + d[1] * py + d[2] * pz);
  }
}

void MotionQP::task_cost_and_bounds(const TaskTargetView& task, bool has_task, const double* qd, double cap) {
  const int nv = n + 1;
  double& h = qp.H[(std::size_t)n * nv + n];
  const double c = 2.0 * kRegularization / dt;
  cap_target_ = std::numeric_limits<double>::quiet_NaN();
  if (!has_task) {
    h = 1.0;
    qp.g[n] = 0.0;
    qp.x_lower()[n] = 0.0;
    qp.x_upper()[n] = 0.0;
    for (int j = 0; j < n; ++j) qp.g[j] = qd[j] * c;
    return;
  }
  const double qv = config.weight_velocity, qpw = config.weight_position;
  const double d1 = task.sigma_dot - task.sigma_dot_ref;             // sd_{k+1} - sd_ref = dt a + d1
  const double d2 = task.sigma + dt * task.sigma_dot - task.sigma_ref;  // s_{k+1} - s_ref = dt^2/2 a + d2
  // cost / dt^2 = Qv (a + d1/dt)^2 + Qp (dt/2 a + d2/dt)^2
  h = 2.0 * (qv + qpw * 0.25 * dt * dt);
  qp.g[n] = 2.0 * (qv * d1 / dt + qpw * 0.5 * d2);
  for (int j = 0; j < n; ++j) qp.g[j] = qd[j] * c;
  const double a_max = task.rotational ? config.task_angular_acceleration : config.task_acceleration;
  const double sd_max = (task.rotational ? config.w_max : config.v_max) * (1.0 - kSpeedMargin);
  double lo = py_max(-a_max, (-sd_max - task.sigma_dot) / dt);
  double hi = py_min(a_max, (sd_max - task.sigma_dot) / dt);
  if (lo > hi) lo = hi = task.sigma_dot > 0 ? -a_max : a_max;  // faster than the limit already: brake
  // the joints' cap is a "should": at most half the deceleration, never infeasible on its own
  const double soft = kCapDecelerationShare * a_max;
  a_lower_ = lo;
  a_upper_ = hi;
  double capped_hi = py_min(hi, py_max((cap - task.sigma_dot) / dt, -soft));
  double capped_lo = py_max(lo, py_min((-cap - task.sigma_dot) / dt, soft));
  if (capped_lo > capped_hi) capped_lo = capped_hi = 0.5 * (capped_lo + capped_hi);
  if (capped_lo > lo)  // the cap's bound, for release_cap
    cap_target_ = capped_hi == hi ? capped_lo : 0.5 * (capped_lo + capped_hi);
  else if (capped_hi < hi)
    cap_target_ = capped_hi;
  qp.x_lower()[n] = capped_lo;
  qp.x_upper()[n] = capped_hi;
}

}  // namespace leadthrough
