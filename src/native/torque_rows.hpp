// Effort-limit rows of (26) and (27): the native twin of leadthrough/motion/torque_rows.py
// (same names, same order; that module's docstring is the specification). No allocation after
// construction.
#pragma once
#include <vector>


#include "robot.hpp"

namespace leadthrough {

// torque_rows.py EFFORT_MARGIN
constexpr double kEffortMargin = 0.05;

class TorqueRows {
 public:
  // robot: the observer's model; tau_max (n) [N m]; viscous, stat, velocity_eps (n): the observer's
  // friction; residual (n) [N m]: the observer's untared residual, read at every update
  TorqueRows(const Robot& robot, const Vec& tau_max, double margin, const Vec& viscous, const Vec& stat,
             const Vec& velocity_eps, const double* residual);
  // the rows at the references q [rad], qd [rad/s] for the joint bounds u_lower, u_upper
  // [rad/s^2]; false (no rows this cycle) when they are not finite
  bool update(const double* q, const double* qd, const double* u_lower, const double* u_upper);

  const int n;
  std::vector<double> A;             // (n, n) row-major B(q) [kg m^2]
  std::vector<double> lower, upper;  // (n) [N m] the rows' bounds on B u
  bool held = false;                 // the last motion QP's solution kept the rows
  std::vector<double> tau_max;       // [N m] (1 - margin) tau_max
  const double* residual;

 private:
  const Robot& robot_;
  pinocchio::Data data_;
  Vec cfg_, qd_, zero_;
  std::vector<double> c_, f_, hold_, viscous_, stat_, inv_eps_;
};

}  // namespace leadthrough
