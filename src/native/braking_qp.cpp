// braking_qp.py: brake within (26c) and (26f), rows softened if they cannot all be kept.
#include <limits>

#include "motion_qps.hpp"

namespace leadthrough {

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();
}

void brake_joints(const double* qd, double dt, const double* u_lower, const double* u_upper, int n, double* out) {
  const double c = -1.0 / dt;
  for (int j = 0; j < n; ++j) {
    double v = qd[j] * c;  // np.clip(v, lo, hi) = min(max(v, lo), hi), nan kept
    if (v < u_lower[j]) v = u_lower[j];
    if (v > u_upper[j]) v = u_upper[j];
    out[j] = v;
  }
}

BrakingQP::BrakingQP(int n_, double dt_, int max_obstacle_rows)
    : n(n_), dt(dt_), qp(n_ + max_obstacle_rows, max_obstacle_rows),
      hard_qp(n_ + max_obstacle_rows, max_obstacle_rows), solver_(n_ + max_obstacle_rows, max_obstacle_rows),
      hard_(n_ + max_obstacle_rows, max_obstacle_rows), soft_(n_ + max_obstacle_rows, max_obstacle_rows) {
  const int nv = qp.n;
  for (int i = 0; i < nv; ++i) qp.H[(std::size_t)i * nv + i] = i < n ? 1.0 : kSoftRowWeight;
}

double BrakingQP::solve(const double* qd, const double* u_lower, const double* u_upper, const double* obstacle_A,
                        const double* obstacle_b, int m_obs, double* out) {
  const int nv = qp.n;
  double time_used = 0.0;
  attempts = 0;
  for (int soft = 0; soft < 2; ++soft) {
    if (soft) {  // keep the first attempt's data for the recorder
      hard_qp.set_rows(qp.m);
      hard_qp.H = qp.H;
      hard_qp.g = qp.g;
      hard_qp.A = qp.A;
      hard_qp.bl = qp.bl;
      hard_qp.bu = qp.bu;
    }
    qp.set_rows(m_obs);
    const double c = 1.0 / dt;
    for (int j = 0; j < n; ++j) {
      qp.g[j] = qd[j] * c;
      qp.x_lower()[j] = u_lower[j];
      qp.x_upper()[j] = u_upper[j];
    }
    for (int j = n; j < nv; ++j) {
      qp.x_lower()[j] = 0.0;
      qp.x_upper()[j] = soft ? kInf : 0.0;
    }
    for (int r = 0; r < m_obs; ++r) {
      double* a = qp.a(r);
      for (int j = 0; j < n; ++j) a[j] = obstacle_A[(std::size_t)r * n + j];
      for (int j = n; j < nv; ++j) a[j] = j == n + r ? -1.0 : 0.0;
      qp.lower()[r] = -kInf;
      qp.upper()[r] = obstacle_b[r];
    }
    for (int j = n + m_obs; j < nv; ++j) qp.x_upper()[j] = 0.0;  // slacks of rows not in use
    QPSolution& sol = soft ? soft_ : hard_;
    solver_.solve(qp, nullptr, sol);
    attempts = soft + 1;
    time_used += sol.solve_time;
    if (sol.ok()) {
      for (int j = 0; j < n; ++j) out[j] = sol.x[j];
      return time_used;
    }
    if (!m_obs) break;
  }
  brake_joints(qd, dt, u_lower, u_upper, n, out);
  return time_used;
}

}  // namespace leadthrough
