// Admittance filters, eqs. (10)-(13), (30), (31): the native twin of
// leadthrough/guidance/admittance.py (same names, same order of operations; that module's
// docstring is the specification). Arguments are validated by the Python adapters
// (guidance/native.py) with the Python block's checks. No allocation after construction.
#pragma once
#include <Eigen/Core>

namespace leadthrough {

using RowMatrix3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;   // numpy's layout

// 1-DOF mu_prj = M sdd + D sd, discretised by eqs. (11), (12)
class AdmittanceFilter {
 public:
  AdmittanceFilter(double mass, double damping, double dt);
  void reset(double sigma = 0.0);
  void update(double mu_prj);                       // a non-finite push counts as zero
  void overwrite(double sigma, double sigma_dot);   // ignored unless both are finite

  double mass, damping, dt;
  double sigma = 0.0, sigma_dot = 0.0, sigma_ddot = 0.0;

 private:
  double a_, b_, c_, e_;   // s' = s + a sd + b mu, sd' = c sd + e mu
};

// p_ref = p0 + sigma e_axis (Sec. 3.3.1)
class TranslationAdmittance {
 public:
  TranslationAdmittance(double mass, double damping, double dt);
  void start(const double* p0, int axis);
  void update(double mu_prj);
  void overwrite_from_position(const double* p_cmd, const double* v_cmd);

  AdmittanceFilter filter;
  int axis = -1;
  Eigen::Vector3d p_ref = Eigen::Vector3d::Zero(), v_ref = Eigen::Vector3d::Zero();

 private:
  void publish();
  Eigen::Vector3d p0_ = Eigen::Vector3d::Zero();
};

// R_ref = exp3(theta e_axis) R0 (eq. 13, design.md Sec. 3)
class RotationAdmittance {
 public:
  RotationAdmittance(double inertia, double damping, double dt);
  void start(const double* R0, int axis);           // R0 row-major (3, 3)
  void update(double mu_prj);
  void overwrite(double theta, double theta_dot);
  void overwrite_from_orientation(const double* R_cmd, const double* omega_cmd);

  AdmittanceFilter filter;
  int axis = -1;
  RowMatrix3 R_ref = RowMatrix3::Identity();
  Eigen::Vector3d omega_ref = Eigen::Vector3d::Zero();

 private:
  void publish();
  RowMatrix3 R0_ = RowMatrix3::Identity();
  Eigen::Matrix3d tmp_ = Eigen::Matrix3d::Identity();   // column-major: log3 returns a column vector
  Eigen::Vector3d w_ = Eigen::Vector3d::Zero();   // theta e_axis
};

// the full wrench, no axis selection (Experiment #4)
class PlainAdmittance6D {
 public:
  PlainAdmittance6D(double mass, double damping, double inertia, double rot_damping, double dt);
  void start(const double* p0, const double* R0);
  void update(const double* wrench);
  void overwrite(const double* p_cmd, const double* R_cmd, const double* twist_cmd);

  double dt;
  Eigen::Vector3d p_ref = Eigen::Vector3d::Zero();
  RowMatrix3 R_ref = RowMatrix3::Identity();
  Eigen::Matrix<double, 6, 1> twist_ref = Eigen::Matrix<double, 6, 1>::Zero(), accel = Eigen::Matrix<double, 6, 1>::Zero();

 private:
  Eigen::Matrix<double, 6, 1> inv_m_, d_, f_, step_;   // step_ = [dp; phi]
  RowMatrix3 Rtmp_ = RowMatrix3::Identity();
};

}  // namespace leadthrough
