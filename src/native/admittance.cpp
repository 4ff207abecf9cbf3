// The admittance filters (admittance.hpp); exp3 and log3 are Pinocchio's, as in the Python block.
#include "admittance.hpp"

#include <cmath>

#if __has_include(<pinocchio/spatial.hpp>)
#include <pinocchio/spatial.hpp>          // Pinocchio 4
#else
#include <pinocchio/spatial/explog.hpp>   // Pinocchio 3
#endif

namespace leadthrough {

namespace {
using RowMap3 = Eigen::Map<const RowMatrix3>;
using CVec3 = Eigen::Map<const Eigen::Vector3d>;
}  // namespace

// -- AdmittanceFilter -----------------------------------------------------------------------
AdmittanceFilter::AdmittanceFilter(double mass_, double damping_, double dt_)
    : mass(mass_), damping(damping_), dt(dt_) {
  const double ratio = dt * damping / mass;
  a_ = dt - 0.5 * dt * ratio;
  b_ = 0.5 * dt * dt / mass;
  c_ = 1.0 - ratio;
  e_ = dt / mass;
}

void AdmittanceFilter::reset(double sigma_) {
  sigma = sigma_;
  sigma_dot = 0.0;
  sigma_ddot = 0.0;
}

void AdmittanceFilter::update(double mu) {
  if (!std::isfinite(mu)) mu = 0.0;
  const double sd = sigma_dot;
  sigma_ddot = (mu - damping * sd) / mass;
  sigma += a_ * sd + b_ * mu;
  sigma_dot = c_ * sd + e_ * mu;
}

void AdmittanceFilter::overwrite(double sigma_, double sigma_dot_) {
  if (!(std::isfinite(sigma_) && std::isfinite(sigma_dot_))) return;  // never poison the filter for good
  sigma = sigma_;
  sigma_dot = sigma_dot_;
}

// -- TranslationAdmittance ------------------------------------------------------------------
TranslationAdmittance::TranslationAdmittance(double mass, double damping, double dt) : filter(mass, damping, dt) {}

void TranslationAdmittance::start(const double* p0, int axis_) {
  axis = axis_;
  p0_ = CVec3(p0);
  filter.reset();
  publish();
}

void TranslationAdmittance::update(double mu_prj) {
  filter.update(mu_prj);
  publish();
}

void TranslationAdmittance::overwrite_from_position(const double* p_cmd, const double* v_cmd) {
  if (axis < 0) return;   // before start() (the adapter raises)
  const int i = axis;
  filter.overwrite(p_cmd[i] - p0_[i], v_cmd[i]);
  publish();
}

void TranslationAdmittance::publish() {
  if (axis < 0) return;
  const int i = axis;
  p_ref = p0_;
  p_ref[i] += filter.sigma;
  v_ref.setZero();
  v_ref[i] = filter.sigma_dot;
}

// -- RotationAdmittance ---------------------------------------------------------------------
RotationAdmittance::RotationAdmittance(double inertia, double damping, double dt) : filter(inertia, damping, dt) {}

void RotationAdmittance::start(const double* R0, int axis_) {
  axis = axis_;
  R0_ = RowMap3(R0);
  w_.setZero();
  omega_ref.setZero();
  filter.reset();
  publish();
}

void RotationAdmittance::update(double mu_prj) {
  filter.update(mu_prj);
  publish();
}

void RotationAdmittance::overwrite(double theta, double theta_dot) {
  filter.overwrite(theta, theta_dot);
  publish();
}

void RotationAdmittance::overwrite_from_orientation(const double* R_cmd, const double* omega_cmd) {
  if (axis < 0) return;   // before start() (the adapter raises)
  // theta + e . log3(R_cmd R_ref^T): log3 near the identity (see the Python block)
  const int i = axis;
  tmp_.noalias() = RowMap3(R_cmd) * R_ref.transpose();
  const double theta = w_[i] + pinocchio::log3(tmp_)[i];
  filter.overwrite(theta, omega_cmd[i]);
  publish();
}

void RotationAdmittance::publish() {
  if (axis < 0) return;
  const int i = axis;
  w_[i] = filter.sigma;
  R_ref.noalias() = pinocchio::exp3(w_) * R0_;
  omega_ref[i] = filter.sigma_dot;
}

// -- PlainAdmittance6D ----------------------------------------------------------------------
PlainAdmittance6D::PlainAdmittance6D(double mass, double damping, double inertia, double rot_damping, double dt_)
    : dt(dt_) {
  inv_m_ << 1.0 / mass, 1.0 / mass, 1.0 / mass, 1.0 / inertia, 1.0 / inertia, 1.0 / inertia;
  d_ << damping, damping, damping, rot_damping, rot_damping, rot_damping;
  f_.setZero();
  step_.setZero();
}

void PlainAdmittance6D::start(const double* p0, const double* R0) {
  p_ref = CVec3(p0);
  R_ref = RowMap3(R0);
  twist_ref.setZero();
  accel.setZero();
}

void PlainAdmittance6D::update(const double* wrench) {
  f_ = Eigen::Map<const Eigen::Matrix<double, 6, 1>>(wrench);
  double sum = 0.0;
  for (int k = 0; k < 6; ++k) sum += f_[k];
  if (!std::isfinite(sum)) f_.setZero();
  // a = (f - D x) / M, step = dt x + dt^2/2 a, x += dt a  (eqs. 11, 12 rearranged)
  const double h = 0.5 * dt * dt;
  for (int k = 0; k < 6; ++k) {
    const double x = twist_ref[k];
    const double a = (f_[k] - d_[k] * x) * inv_m_[k];
    accel[k] = a;
    step_[k] = a * h + x * dt;
    twist_ref[k] = x + a * dt;
  }
  p_ref += step_.head<3>();
  Rtmp_.noalias() = pinocchio::exp3(step_.tail<3>()) * R_ref;
  R_ref = Rtmp_;
}

void PlainAdmittance6D::overwrite(const double* p_cmd, const double* R_cmd, const double* twist_cmd) {
  p_ref = CVec3(p_cmd);
  R_ref = RowMap3(R_cmd);
  twist_ref = Eigen::Map<const Eigen::Matrix<double, 6, 1>>(twist_cmd);
}

}  // namespace leadthrough
