// Momentum observer, eqs. (6), (7): the native twin of leadthrough/estimation/observer.py
// (same names, same order of operations; that module's docstring is the specification).
#pragma once
#include <Eigen/Eigenvalues>

#include "robot.hpp"

namespace leadthrough {

enum ObserverStatus : int { OBSERVER_OK = 0, OBSERVER_DAMPED = 1, OBSERVER_BAD_INPUT = 2 };

// mu = (J^T)^+ r, damped near singularities (DampedPseudoInverse in observer.py)
class DampedPseudoInverse {
 public:
  DampedPseudoInverse(int n, double singular_eps, double damping_max);
  bool apply(const Mat6X& J, const Vec& r, Eigen::Matrix<double, 6, 1>& out);
  double damping = 0.0, s_min = 0.0;

 private:
  int n_, rank_, skip_;
  double eps_, lambda_max_;
  Eigen::Matrix<double, 6, 6> A_;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> eig_;
  Eigen::Matrix<double, 6, 1> Jr_, c_, w_;
};

class MomentumObserver {
 public:
  MomentumObserver(const Robot& robot, double dt, const Vec& gain, const Vec& viscous,
                   const Vec& stat, const Vec& velocity_eps, double singular_eps, double damping_max,
                   int tcp_frame);
  void reset(const double* q, const double* qd);   // q, qd finite (checked by the caller)
  // one cycle; returns false when the sample was bad (held, status BAD_INPUT)
  bool update(const double* q, const double* qd, const double* tau, bool shape_ok);
  void tare();
  void clear_tare();

  int n;
  double dt;
  Vec gain, k_eff, viscous, stat;
  Vec inv_eps;  // 1 / eps per joint [s/rad]
  // state and outputs (exposed to Python as arrays that alias these buffers)
  Vec p0, v, p, beta, last_rate, f, r_new, tmp, residual_raw, residual, bias;
  Eigen::Matrix<double, 6, 1> wrench;
  bool tared = false, initialised = false;
  int status = OBSERVER_OK;
  double damping = 0.0, s_min = 0.0;
  long bad_samples = 0, cycles = 0;

 private:
  void bad_sample();
  const Robot& robot_;
  pinocchio::Data data_;
  int tcp_;
  Vec cfg_;
  Mat6X J_;
  DampedPseudoInverse pinv_;
};

}  // namespace leadthrough
