// redundancy_qp.py: eq. (27) as corrected in design.md, with the pull to the rest posture.
#include <algorithm>
#include <limits>
#include <utility>

#include "motion_qps.hpp"

namespace leadthrough {

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();
}

RedundancyQP::RedundancyQP(int n_, double dt, int max_obstacle_rows)
    : n(n_), qp(n_, 6 + max_obstacle_rows + n_), q_rest(n_, 0.0), solver_(n_, 6 + max_obstacle_rows + n_),
      sol_(n_, 6 + max_obstacle_rows + n_), warm_(n_, 6 + max_obstacle_rows + n_), pull_(n_, 0.0) {
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) qp.H[(std::size_t)i * n + j] = i == j ? dt : 0.0;
}

void RedundancyQP::set_rest_posture(const double* rest, double gain) {
  has_rest = rest != nullptr;
  if (has_rest) std::copy(rest, rest + n, q_rest.begin());
  rest_gain = gain;
}

void RedundancyQP::set_pull_scale(double scale) { pull_scale = std::min(std::max(scale, 0.0), 1.0); }

const QPSolution& RedundancyQP::solve(const double* J_next, const double* q, const double* qd, const double* u0,
                                      const double* u_lower, const double* u_upper, const double* obstacle_A,
                                      const double* obstacle_b, int m_obs) {
  const TorqueRows* torque = torque_rows;
  const int m_torque = torque != nullptr && torque->held ? n : 0;
  qp.set_rows(6 + m_obs + m_torque);
  for (int j = 0; j < n; ++j) qp.g[j] = qd[j];
  const double gain = rest_gain * pull_scale;
  if (gain != 0.0 && has_rest) {
    for (int j = 0; j < n; ++j) {
      pull_[j] = q_rest[j] - q[j];
      pull_[j] *= gain;
      qp.g[j] -= pull_[j];
    }
  }
  for (int r = 0; r < 6; ++r) {
    double* a = qp.a(r);
    double ju0 = 0.0;
    for (int j = 0; j < n; ++j) {
      a[j] = J_next[(std::size_t)r * n + j];
      ju0 += a[j] * u0[j];
    }
    qp.lower()[r] = ju0;
    qp.upper()[r] = ju0;
  }
  for (int r = 0; r < m_obs; ++r) {
    double* a = qp.a(6 + r);
    for (int j = 0; j < n; ++j) a[j] = obstacle_A[(std::size_t)r * n + j];
    qp.lower()[6 + r] = -kInf;
    qp.upper()[6 + r] = obstacle_b[r];
  }
  if (m_torque) {
    const int start = 6 + m_obs;
    for (int r = 0; r < n; ++r) {
      double* a = qp.a(start + r);
      for (int j = 0; j < n; ++j) a[j] = torque->A[(std::size_t)r * n + j];
      qp.lower()[start + r] = torque->lower[r];
      qp.upper()[start + r] = torque->upper[r];
    }
  }
  for (int j = 0; j < n; ++j) {
    qp.x_lower()[j] = u_lower[j];
    qp.x_upper()[j] = u_upper[j];
  }
  solver_.solve(qp, has_warm_ ? &warm_ : nullptr, sol_);
  if (sol_.ok()) {
    std::swap(sol_, warm_);
    has_warm_ = true;
    return warm_;
  }
  has_warm_ = false;
  return sol_;
}

}  // namespace leadthrough
