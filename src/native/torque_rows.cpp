// torque_rows.py: the effort-limit rows, line by line as TorqueRows.update computes them.
#include "torque_rows.hpp"

#include <cmath>
#include <stdexcept>

#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/rnea.hpp>

#include "python_rules.hpp"

namespace leadthrough {

namespace pin = pinocchio;

TorqueRows::TorqueRows(const Robot& robot, const Vec& tau_max_, double margin, const Vec& viscous, const Vec& stat,
                       const Vec& velocity_eps, const double* residual_)
    : n(robot.n), A((std::size_t)robot.n * robot.n, 0.0), lower(robot.n, 0.0), upper(robot.n, 0.0),
      tau_max(robot.n, 0.0), residual(residual_), robot_(robot), data_(robot.model), cfg_(robot.model.nq),
      qd_(robot.n), zero_(Vec::Zero(robot.n)), c_(robot.n, 0.0), f_(robot.n, 0.0), hold_(robot.n, 0.0),
      viscous_(robot.n), stat_(robot.n), inv_eps_(robot.n) {
  if (tau_max_.size() != n || viscous.size() != n || stat.size() != n || velocity_eps.size() != n)
    throw std::invalid_argument("torque_rows: tau_max and friction must have one entry per joint");
  if (!(margin >= 0.0 && margin < 1.0)) throw std::invalid_argument("torque_rows.margin: must be in [0, 1)");
  for (int i = 0; i < n; ++i) {
    tau_max[i] = tau_max_[i] * (1.0 - margin);
    viscous_[i] = viscous[i];
    stat_[i] = stat[i];
    inv_eps_[i] = 1.0 / velocity_eps[i];
  }
}

bool TorqueRows::update(const double* q, const double* qd, const double* u_lower, const double* u_upper) {
  robot_.configuration(q, cfg_);
  for (int i = 0; i < n; ++i) qd_[i] = qd[i];
  // c = C qd + G + F - r;  rnea at qdd = 0 gives C qd + G
  pin::rnea(robot_.model, data_, PinArg(cfg_), PinArg(qd_), PinArg(zero_));
  for (int i = 0; i < n; ++i) {
    double s = qd[i] * inv_eps_[i];
    s = np_min(s, 1.0);
    s = np_max(s, -1.0);
    f_[i] = s * stat_[i] + viscous_[i] * qd[i];  // FrictionParameters.torque
    c_[i] = data_.tau[i];
    c_[i] += f_[i];
    c_[i] -= residual[i];
  }
  pin::crba(robot_.model, data_, PinArg(cfg_), pin::Convention::LOCAL);
  data_.M.triangularView<Eigen::StrictlyLower>() = data_.M.transpose().triangularView<Eigen::StrictlyLower>();
  bool finite = true;
  double sum = 0.0;
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      A[(std::size_t)i * n + j] = data_.M(i, j);
      sum += data_.M(i, j);
    }
    upper[i] = tau_max[i] - c_[i];
    lower[i] = -tau_max[i];
    lower[i] -= c_[i];
  }
  // never empty the bounds: hold the torque of u_hold = clip(0, u_inf, u_sup)
  for (int j = 0; j < n; ++j) hold_[j] = np_min(np_max(0.0, u_lower[j]), u_upper[j]);
  for (int i = 0; i < n; ++i) {
    double t = 0.0;
    for (int j = 0; j < n; ++j) t += A[(std::size_t)i * n + j] * hold_[j];
    lower[i] = np_min(lower[i], t);
    upper[i] = np_max(upper[i], t);
    sum += upper[i] + lower[i];
  }
  finite = std::isfinite(sum);
  return finite;
}

}  // namespace leadthrough
