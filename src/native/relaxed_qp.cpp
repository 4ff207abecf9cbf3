// relaxed_qp.py: (26) with a slack on (26b), least slack first, then tracking.
#include <cmath>
#include <limits>

#include "motion_qps.hpp"

namespace leadthrough {

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();
}

RelaxedMotionQP::RelaxedMotionQP(int n_, int max_rows)
    : n(n_), qp(n_ + 7, max_rows), first_qp(n_ + 7, max_rows), solver_(n_ + 7, max_rows),
      first_(n_ + 7, max_rows), second_(n_ + 7, max_rows), slack_{}, band_{} {
  const int nv = n + 7;
  for (int i = 0; i < n; ++i) qp.H[(std::size_t)i * nv + i] = 2.0 * kRegularization;
  for (int r = 0; r < 6; ++r) qp.a(r)[n + 1 + r] = -1.0;
  for (int j = n + 1; j < nv; ++j) {
    qp.x_lower()[j] = -kInf;
    qp.x_upper()[j] = kInf;
  }
}

const QPSolution& RelaxedMotionQP::solve(const QP& strict) {
  const int nv = n + 7, ns = n + 1, m = strict.m;
  solved_second = false;
  qp.set_rows(m);
  for (int r = 0; r < m; ++r) {
    double* a = qp.a(r);
    const double* s = strict.a(r);
    for (int j = 0; j < ns; ++j) a[j] = s[j];
    if (r >= 6)
      for (int j = ns; j < nv; ++j) a[j] = 0.0;
    qp.lower()[r] = strict.bl[ns + r];
    qp.upper()[r] = strict.bu[ns + r];
  }
  for (int j = 0; j < ns; ++j) {
    qp.x_lower()[j] = strict.bl[j];
    qp.x_upper()[j] = strict.bu[j];
  }
  for (int j = ns; j < nv; ++j) {
    qp.x_lower()[j] = -kInf;
    qp.x_upper()[j] = kInf;
  }
  // 1. least slack: the tracking cost only breaks ties
  for (int i = 0; i < ns; ++i) {
    for (int j = 0; j < ns; ++j) qp.H[(std::size_t)i * nv + j] = strict.H[(std::size_t)i * ns + j] * kTrackingShare;
    qp.g[i] = strict.g[i] * kTrackingShare;
  }
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) qp.H[(std::size_t)i * nv + j] += i == j ? 2.0 * kRegularization : 0.0;
  for (int i = ns; i < nv; ++i)
    for (int j = ns; j < nv; ++j) qp.H[(std::size_t)i * nv + j] = i == j ? 2.0 : 0.0;
  solver_.solve(qp, nullptr, first_);
  if (!first_.ok()) return first_;
  first_qp.set_rows(m);
  first_qp.H = qp.H;  // same sizes: copies, no allocation
  first_qp.g = qp.g;
  first_qp.A = qp.A;
  first_qp.bl = qp.bl;
  first_qp.bu = qp.bu;
  // 2. track the task with the slack held where the first solve put it
  for (int k = 0; k < 6; ++k) {
    slack_[k] = first_.x[ns + k];
    band_[k] = std::fabs(slack_[k]);
    band_[k] *= 1e-6;
    band_[k] += kSlackTolerance;
    qp.x_lower()[ns + k] = slack_[k] - band_[k];
    qp.x_upper()[ns + k] = slack_[k] + band_[k];
  }
  for (int i = 0; i < ns; ++i) {
    for (int j = 0; j < ns; ++j) qp.H[(std::size_t)i * nv + j] = strict.H[(std::size_t)i * ns + j];
    qp.g[i] = strict.g[i];
  }
  solver_.solve(qp, &first_, second_);
  solved_second = true;
  return second_.ok() ? second_ : first_;
}

// [m/s^2 or rad/s^2] norm of the (26b) slack of a solution (relaxed_qp.py: RelaxedMotionQP.slack)
double RelaxedMotionQP::slack(const QPSolution& sol) const {
  double sum = 0.0;
  for (int k = 0; k < 6; ++k) sum += sol.x[n + 1 + k] * sol.x[n + 1 + k];
  return std::sqrt(sum);
}

}  // namespace leadthrough
