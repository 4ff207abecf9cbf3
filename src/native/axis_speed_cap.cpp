#include "axis_speed_cap.hpp"
#include "python_rules.hpp"

#include <cmath>
#include <limits>

namespace leadthrough {

namespace {
constexpr double INF = std::numeric_limits<double>::infinity();
// ndarray.min(): NaN if any entry is NaN
inline double np_min_of(const Eigen::VectorXd& v) {
  double m = INF;
  for (Eigen::Index i = 0; i < v.size(); ++i) m = np_min(m, v[i]);
  return m;
}
// dposv (OpenBLAS's potrf, as scipy calls it) fails on a pivot <= 0 and lets a NaN through, as Eigen's LLT
template <class L> bool cholesky_ok(const L& llt) { return llt.info() == Eigen::Success; }
}  // namespace

AxisSpeedCap::AxisSpeedCap(int n_, const double* q_min_, const double* q_max_, const double* qd_max,
                           const double* qdd_max, double dt_, double braking_time_)
    : n(n_), dt(dt_), braking_time(braking_time_), llt_(n_) {
  q_min = Eigen::Map<const Eigen::VectorXd>(q_min_, n);
  q_max = Eigen::Map<const Eigen::VectorXd>(q_max_, n);
  qd_share_ = AXIS_SPEED_SHARE * Eigen::Map<const Eigen::VectorXd>(qd_max, n);
  qdd_share_ = AXIS_SPEED_SHARE * Eigen::Map<const Eigen::VectorXd>(qdd_max, n);
  step_margin_ = (dt * dt) * Eigen::Map<const Eigen::VectorXd>(qdd_max, n);   // [rad] twice (26c)'s worst-case step
  for (Eigen::VectorXd* v : {&w_, &last_w_, &dw_, &absw_, &cap_, &room_, &decel_, &rhs_, &x_, &w_held_, &c_, &k_row_, &h_row_})
    v->setZero(n);
  JJt_.setZero();
  x6_.setZero();
  residual_.setZero();
  ja6_.setZero();
  normal_.setZero(n, n);
  llt_.compute(Eigen::MatrixXd::Identity(n, n));   // sizes its workspace here, not in the cycle
}

double AxisSpeedCap::update(const double* J_, const double* q, const double* gamma_, double sigma,
                            double sigma_dot, double sigma_dot_ref, double deceleration, int rows,
                            const double* rows_A, const double* rows_room) {
  const Eigen::Map<const RowMat6X> J(J_, 6, n);
  const Eigen::Map<const Eigen::Matrix<double, 6, 1>> gamma_map(gamma_);
  const Eigen::Matrix<double, 6, 1> gamma = gamma_map;
  JJt_.noalias() = J * J.transpose();
  JJt_.diagonal().array() += 1e-10;
  llt6_.compute(JJt_);   // (J J^T)^-1 Gamma, J J^T symmetric positive
  if (!cholesky_ok(llt6_)) return 0.0;
  x6_ = llt6_.solve(gamma);
  w_.noalias() = J.transpose() * x6_;
  const double direction = sigma_dot_ref != 0.0 ? sigma_dot_ref : sigma_dot;
  double limit = joint_cap(w_, q, direction, deceleration);
  if (rows_A != nullptr && rows > 0) {
    // near obstacles: either w at the speed the blocking rows' dampers allow, or the motion
    // that keeps those rows at its own joint cap, whichever is faster
    const double row_cap = constrained_motion(J, gamma, w_, rows, rows_A, rows_room, direction < 0.0 ? -1.0 : 1.0,
                                              std::fabs(sigma_dot));
    if (row_cap < limit) {
      const double held_cap = has_held_ ? joint_cap(w_held_, q, direction, deceleration) : 0.0;
      if (held_cap > row_cap) {
        w_ = w_held_;
        limit = held_cap;
      } else {
        limit = row_cap;
      }
    }
    limit = py_min(limit, row_holds(J, w_, q, direction, deceleration, rows, rows_A, rows_room, limit));
  }
  const double ds = sigma - last_sigma_;
  const bool moved = std::fabs(ds) > 1e-7;
  if (has_last_w_ && moved) {
    for (int i = 0; i < n; ++i) {
      double c = std::fabs(w_[i] - last_w_[i]);
      c /= std::fabs(ds);
      c += 1e-300;
      dw_[i] = qdd_share_[i] / c;
    }
    limit = py_min(limit, std::sqrt(np_min_of(dw_)));
  }
  if (moved || !has_last_w_) {
    last_w_ = w_;
    last_sigma_ = sigma;
    has_last_w_ = true;
  }
  return limit;
}

double AxisSpeedCap::joint_cap(const Eigen::VectorXd& w, const double* q, double direction, double deceleration) {
  // the axis brakes at most as hard as the cap may ask and as every joint's share of its
  // acceleration limit allows, planned at BRAKING_SHARE of the deceleration so that an axis
  // above the curve catches up (axis_speed_cap.py: _joint_cap)
  double axis = deceleration * BRAKING_SHARE;
  if (direction != 0.0)
    for (int i = 0; i < n; ++i) axis = py_min(axis, qdd_share_[i] / (std::fabs(w[i]) + 1e-300));
  for (int i = 0; i < n; ++i) {
    const double absw = std::fabs(w[i]) + 1e-300;   // a joint the axis does not move has no limit
    double cap = qd_share_[i];
    if (direction != 0.0) {
      // room to the limit each joint is heading for, and the speed that still stops there
      const bool heading_up = (w[i] > 0.0) == (direction > 0.0);
      double room = heading_up ? q_max[i] - q[i] : q[i] - q_min[i];
      room = np_max(room, 0.0);
      // v^2 + 2 a_i dt v = 2 a_i (room - dt^2 qdd_max): the discrete braking distance, one
      // step of travel and twice (26c)'s worst-case step (axis_speed_cap.py: _joint_cap)
      room -= step_margin_[i];
      room = np_max(room, 0.0);
      double decel = absw * axis;
      room *= decel;
      room *= 2.0;
      decel *= dt;   // a_i dt [rad/s]
      room += decel * decel;
      cap = np_min(cap, std::sqrt(room) - decel);   // (continuous joints: inf room, no effect)
    }
    cap_[i] = cap / absw;
  }
  return np_min_of(cap_);
}

double AxisSpeedCap::row_holds(const Eigen::Map<const RowMat6X>& J, const Eigen::VectorXd& w, const double* q,
                               double direction, double deceleration, int rows, const double* rows_A,
                               const double* rows_room, double limit) {
  // each row with room on its own: ROW_SHARE of its binding speed along w, or the fastest
  // speed at which the null space holds it at its damper's speed (axis_speed_cap.py: _row_holds)
  double cap = INF;
  const double sign = direction < 0.0 ? -1.0 : 1.0;
  const double w_norm = std::sqrt(w.squaredNorm());
  // the deceleration the axis plans with (as in joint_cap), and the speed up to which it can
  // follow a falling share (axis_speed_cap.py: _row_holds)
  double brake = deceleration * BRAKING_SHARE, slowest = INF;
  for (int j = 0; j < n; ++j) slowest = np_min(slowest, qdd_share_[j] / (std::fabs(w[j]) + 1e-300));
  brake = py_min(brake, slowest);
  const double tb = braking_time;
  const double v_star = brake * tb / ROW_SHARE;
  const double adt = brake * dt;
  for (int r = 0; r < rows; ++r) {
    const double room = rows_room[r];
    if (!(room >= ROW_ROOM)) continue;
    const Eigen::Map<const Eigen::VectorXd> a(rows_A + static_cast<std::ptrdiff_t>(r) * n, n);
    const double aw = a.dot(w);
    const double approach = aw * sign;
    const double scale = std::sqrt(a.squaredNorm()) + 1e-300;
    if (!(approach > 1e-9 * scale * w_norm)) continue;
    const double binding = room * dt / approach;   // sd_i
    double bound = ROW_SHARE * binding;              // sd <= share room dt / (A w)
    if (bound > v_star) {   // the braking curve that meets the falling share at v*
      const double reach = v_star * v_star + 2.0 * brake * tb * (binding - v_star / ROW_SHARE);
      bound = py_min(bound, std::sqrt(adt * adt + reach) - adt);
    }
    if (!(bound < limit)) continue;
    // N a^T = a^T - J^T (J J^T)^-1 J a^T
    ja6_.noalias() = J * a;
    x6_ = llt6_.solve(ja6_);
    k_row_.noalias() = J.transpose() * x6_;
    k_row_ = a - k_row_;
    const double na = k_row_.dot(a);   // a N a^T = |N a^T|^2
    if (na > ROW_HOLDABLE * scale * scale) {
      k_row_ *= dt / na;   // kappa = N c^T / (c N c^T): c kappa = 1, J kappa = 0
      // joint j allows sd in [(-share_j - s_j room k_j) / |h_j|, (share_j - s_j room k_j) / |h_j|],
      // s_j = copysign(1, h_j) (+0 counts as positive): the smallest upper end is the hold's
      // speed, and a hold below the largest lower end is none (axis_speed_cap.py: _row_holds)
      double speed = INF, floor = -INF;
      for (int j = 0; j < n; ++j) {
        const double hj = w[j] * sign - k_row_[j] * (approach / dt);   // h = sign w - (c w sign) kappa
        h_row_[j] = hj;
        const double absh = std::fabs(hj) + 1e-300;
        const double side = std::copysign(1.0, hj) * k_row_[j] * room;   // s_j room k_j
        speed = np_min(speed, (qd_share_[j] - side) / absh);
        floor = np_max(floor, (-qd_share_[j] - side) / absh);
      }
      if (speed > 0.0) {
        for (int j = 0; j < n; ++j) h_row_[j] = (h_row_[j] + (room / speed) * k_row_[j]) * sign;
        const double held = py_min(speed, joint_cap(h_row_, q, direction, deceleration));
        if (held >= floor && held > bound) bound = held;   // Python's max(bound, held)
      }
    }
    cap = py_min(cap, bound);
  }
  return cap;
}

double AxisSpeedCap::constrained_motion(const Eigen::Map<const RowMat6X>& J, const Eigen::Matrix<double, 6, 1>& gamma,
                                        const Eigen::VectorXd& w, int rows, const double* rows_A,
                                        const double* rows_room, double sign, double speed) {
  has_held_ = false;
  const double w_norm = std::sqrt(w.squaredNorm());
  // a near row (almost no room) that w approaches: its binding speed room dt / (A w) along w
  // (qd = w sd, the row (A / dt) qd <= room), or -1 for any other row
  auto binding = [&](int r) {
    if (!(rows_room[r] < ROW_ROOM)) return -1.0;
    const Eigen::Map<const Eigen::VectorXd> a(rows_A + static_cast<std::ptrdiff_t>(r) * n, n);
    const double approach = a.dot(w) * sign;
    const double scale = std::sqrt(a.squaredNorm()) + 1e-300;
    if (!(approach > 1e-9 * scale * w_norm)) return -1.0;
    return rows_room[r] / approach;
  };
  double row_cap = INF;
  int hits = 0, held_rows = 0;
  normal_.noalias() = J.transpose() * J;
  for (int r = 0; r < rows; ++r) {
    const double b = binding(r);
    if (b < 0.0) continue;
    row_cap = np_min(row_cap, b);
    ++hits;
    if (!(b * dt <= speed)) continue;   // held: the rows the axis's current speed makes bind
    const Eigen::Map<const Eigen::VectorXd> a(rows_A + static_cast<std::ptrdiff_t>(r) * n, n);
    c_ = a / (std::sqrt(a.squaredNorm()) + 1e-300);   // unit row: c w = 0 to hold
    normal_.noalias() += c_ * c_.transpose();
    ++held_rows;
  }
  if (hits == 0) return INF;
  row_cap *= dt;
  if (held_rows == 0) return row_cap;
  normal_.diagonal().array() += ROW_DAMPING;
  rhs_.noalias() = J.transpose() * gamma;
  llt_.compute(normal_);
  if (cholesky_ok(llt_)) {
    x_ = llt_.solve(rhs_);
    residual_.noalias() = J * x_;
    residual_ -= gamma;
    double held = 0.0;   // |C x|^2, streamed over the same rows
    for (int r = 0; r < rows; ++r) {
      const double b = binding(r);
      if (b < 0.0 || !(b * dt <= speed)) continue;
      const Eigen::Map<const Eigen::VectorXd> a(rows_A + static_cast<std::ptrdiff_t>(r) * n, n);
      const double cx = a.dot(x_) / (std::sqrt(a.squaredNorm()) + 1e-300);
      held += cx * cx;
    }
    if (std::sqrt(residual_.squaredNorm()) + std::sqrt(held) < ROW_CONFLICT) {
      w_held_ = x_;
      has_held_ = true;
    }
  }
  return row_cap;
}

}  // namespace leadthrough
