#include "joint_bounds.hpp"
#include "python_rules.hpp"

#include <cmath>
#include <limits>

namespace leadthrough {

JointAccelerationBounds::JointAccelerationBounds(int n_, const double* q_min, const double* q_max,
                                                 const double* qd_max_, const double* qdd_max_, double dt_,
                                                 double position_margin)
    : n(n_), dt(dt_) {
  q_min_ = Eigen::Map<const Eigen::VectorXd>(q_min, n);
  q_max_ = Eigen::Map<const Eigen::VectorXd>(q_max, n);
  q_min_inner = q_min_.array() + position_margin;
  q_max_inner = q_max_.array() - position_margin;
  q_lo = q_min_inner;
  q_hi = q_max_inner;
  qd_max = Eigen::Map<const Eigen::VectorXd>(qd_max_, n);
  qdd_max = Eigen::Map<const Eigen::VectorXd>(qdd_max_, n);
  lower.setZero(n);
  upper.setZero(n);
}

void JointAccelerationBounds::reset(const double* q) {
  for (int i = 0; i < n; ++i) {
    q_hi[i] = np_max(q_max_inner[i], np_min(q[i], q_max_[i]));
    q_lo[i] = np_min(q_min_inner[i], np_max(q[i], q_min_[i]));
  }
}

void JointAccelerationBounds::update(const double* q, const double* qd) {
  const double h = 0.5 * dt * dt, step_gain = 2.0 / (dt * dt);
  for (int i = 0; i < n; ++i) {
    const double a = qdd_max[i];
    // a widened bound closes behind a joint that moves inwards (never below the inner limit)
    q_hi[i] = np_min(q_hi[i], np_max(q[i], q_max_inner[i]));
    q_lo[i] = np_max(q_lo[i], np_min(q[i], q_min_inner[i]));
    double lo = -a, hi = a;
    // velocity limits on qd_{k+1}
    hi = np_min(hi, (qd_max[i] - qd[i]) / dt);
    lo = np_max(lo, (qd_max[i] + qd[i]) / -dt);
    // position limits with braking room; the worst-case q_{k+1} uses |u| = a
    const double worst_step = dt * qd[i];
    if (std::isfinite(q_max_inner[i])) {
      double room = q_hi[i] - q[i];
      room -= worst_step;
      room -= h * a;
      room = np_max(room, 0.0);
      const double brake = (std::sqrt(room * (2.0 * a)) - qd[i]) / dt;   // fastest qd_{k+1} that still stops
      hi = np_min(hi, brake);
      hi = np_min(hi, ((q_hi[i] - q[i]) - worst_step) * step_gain);   // the step itself
    }
    if (std::isfinite(q_min_inner[i])) {
      double room = q[i] - q_lo[i];
      room += worst_step;
      room -= h * a;
      room = np_max(room, 0.0);
      const double brake = (-std::sqrt(room * (2.0 * a)) - qd[i]) / dt;
      lo = np_max(lo, brake);
      lo = np_max(lo, ((q_lo[i] - q[i]) - worst_step) * step_gain);
    }
    // outside the viable set: brake as hard as the acceleration limit allows
    hi = np_max(hi, -a);
    lo = np_min(lo, a);
    lo = np_min(lo, hi);
    lower[i] = lo;
    upper[i] = hi;
  }
}

}  // namespace leadthrough
