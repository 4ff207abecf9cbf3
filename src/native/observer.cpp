// The Pinocchio translation unit: the robot model and the momentum observer (observer.hpp).
#include "observer.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>

#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/rnea.hpp>

namespace leadthrough {

namespace pin = pinocchio;

// -- Robot --------------------------------------------------------------------------------
void Robot::add_joint(const std::string& type, const Eigen::Vector3d& axis, int parent,
                      const Eigen::Matrix4d& placement, double mass, const Eigen::Vector3d& lever,
                      const Eigen::Matrix3d& inertia, const std::string& name) {
  const pin::SE3 M(Eigen::Matrix3d(placement.topLeftCorner<3, 3>()), Eigen::Vector3d(placement.topRightCorner<3, 1>()));
  pin::JointIndex id;
  bool cont = false;
  if (type == "JointModelRX") id = model.addJoint(parent, pin::JointModelRX(), M, name);
  else if (type == "JointModelRY") id = model.addJoint(parent, pin::JointModelRY(), M, name);
  else if (type == "JointModelRZ") id = model.addJoint(parent, pin::JointModelRZ(), M, name);
  else if (type == "JointModelRevoluteUnaligned") id = model.addJoint(parent, pin::JointModelRevoluteUnaligned(axis), M, name);
  else if (type == "JointModelPX") id = model.addJoint(parent, pin::JointModelPX(), M, name);
  else if (type == "JointModelPY") id = model.addJoint(parent, pin::JointModelPY(), M, name);
  else if (type == "JointModelPZ") id = model.addJoint(parent, pin::JointModelPZ(), M, name);
  else if (type == "JointModelPrismaticUnaligned") id = model.addJoint(parent, pin::JointModelPrismaticUnaligned(axis), M, name);
  else if (type == "JointModelRUBX") { id = model.addJoint(parent, pin::JointModelRUBX(), M, name); cont = true; }
  else if (type == "JointModelRUBY") { id = model.addJoint(parent, pin::JointModelRUBY(), M, name); cont = true; }
  else if (type == "JointModelRUBZ") { id = model.addJoint(parent, pin::JointModelRUBZ(), M, name); cont = true; }
  else if (type == "JointModelRevoluteUnboundedUnaligned") {
    id = model.addJoint(parent, pin::JointModelRevoluteUnboundedUnaligned(axis), M, name);
    cont = true;
  } else {
    throw std::invalid_argument("joint type " + type + " is not supported by the native back end");
  }
  model.inertias[id] = pin::Inertia(mass, lever, inertia);
  idx_q.push_back(model.joints[id].idx_q());
  idx_v.push_back(model.joints[id].idx_v());
  continuous.push_back(cont);
}

int Robot::add_frame(const std::string& name, int parent_joint, const Eigen::Matrix4d& placement) {
  const pin::SE3 M(Eigen::Matrix3d(placement.topLeftCorner<3, 3>()), Eigen::Vector3d(placement.topRightCorner<3, 1>()));
  return static_cast<int>(model.addFrame(pin::Frame(name, parent_joint, 0, M, pin::OP_FRAME), false));
}

void Robot::finish(const Vec& armature, const Eigen::Vector3d& gravity) {
  n = model.nv;
  if (armature.size() != n) throw std::invalid_argument("armature must have one entry per joint");
  model.armature = armature;
  model.gravity.linear(gravity);
}

// -- DampedPseudoInverse --------------------------------------------------------------------
DampedPseudoInverse::DampedPseudoInverse(int n, double singular_eps, double damping_max)
    : n_(n), rank_(n < 6 ? n : 6), skip_(6 - (n < 6 ? n : 6)), eps_(singular_eps), lambda_max_(damping_max) {
  A_.setZero();
  Jr_.setZero();
  c_.setZero();
  w_.setZero();
}

bool DampedPseudoInverse::apply(const Mat6X& J, const Vec& r, Eigen::Matrix<double, 6, 1>& out) {
  A_.noalias() = J * J.transpose();
  eig_.compute(A_);                       // ascending eigenvalues, eigenvectors in columns
  const bool ok = eig_.info() == Eigen::Success;
  w_ = eig_.eigenvalues();
  const auto& U = eig_.eigenvectors();
  Jr_.noalias() = J * r;
  const double s2_min = std::max(w_[skip_], 0.0);
  s_min = std::sqrt(s2_min);
  const double eps2 = eps_ * eps_;
  double lam2;
  if (s2_min >= eps2 && ok) lam2 = 0.0;
  else lam2 = lambda_max_ * lambda_max_ * std::max(0.0, 1.0 - s2_min / eps2);
  damping = std::sqrt(lam2);
  c_.noalias() = U.transpose() * Jr_;     // U^T (J r)
  if (skip_) {
    c_.head(skip_).setZero();
    w_ = w_.cwiseMax(1e-300);
  }
  w_.array() += lam2;
  c_.array() /= w_.array();
  out.noalias() = U * c_;
  return lam2 > 0.0;
}

// -- MomentumObserver -----------------------------------------------------------------------
MomentumObserver::MomentumObserver(const Robot& robot, double dt_, const Vec& gain_, const Vec& viscous_,
                                   const Vec& stat_, const Vec& velocity_eps, double singular_eps,
                                   double damping_max, int tcp_frame)
    : n(robot.n), dt(dt_), gain(gain_), viscous(viscous_), stat(stat_), inv_eps(velocity_eps.cwiseInverse()),
      robot_(robot), data_(robot.model), tcp_(tcp_frame), pinv_(robot.n, singular_eps, damping_max) {
  if (gain.size() != n || viscous.size() != n || stat.size() != n || velocity_eps.size() != n)
    throw std::invalid_argument("observer: gain and friction must have one entry per joint");
  k_eff = (gain.array() / (1.0 + dt * gain.array())).matrix();
  for (Vec* x : {&p0, &v, &p, &beta, &last_rate, &f, &r_new, &tmp, &residual_raw, &residual, &bias})
    x->setZero(n);
  wrench.setZero();
  cfg_.setZero(robot.model.nq);
  J_.setZero(6, n);
}

void MomentumObserver::reset(const double* q, const double* qd) {
  Eigen::Map<const Vec> qv(q, n), qdv(qd, n);
  robot_.configuration(qv, cfg_);
  pin::crba(robot_.model, data_, PinArg(cfg_), pin::Convention::LOCAL);
  data_.M.triangularView<Eigen::StrictlyLower>() = data_.M.transpose().triangularView<Eigen::StrictlyLower>();
  p0.noalias() = data_.M * qdv;
  v.setZero();
  last_rate.setZero();
  residual_raw.setZero();
  residual = residual_raw - bias;
  wrench.setZero();
  status = OBSERVER_OK;
  bad_samples = 0;
  cycles = 0;
  initialised = true;
}

void MomentumObserver::tare() {
  bias = residual_raw;
  tared = true;
  residual = residual_raw - bias;
}

void MomentumObserver::clear_tare() {
  bias.setZero();
  tared = false;
  residual = residual_raw;
}

void MomentumObserver::bad_sample() {
  status = OBSERVER_BAD_INPUT;
  bad_samples += 1;
  if (initialised) {
    tmp = last_rate * dt;
    v += tmp;
  }
}

bool MomentumObserver::update(const double* q, const double* qd, const double* tau, bool shape_ok) {
  if (!shape_ok) { bad_sample(); return false; }
  Eigen::Map<const Vec> qv(q, n), qdv(qd, n), tauv(tau, n);
  if (!initialised) {
    if (!(qv.allFinite() && qdv.allFinite())) { bad_sample(); return false; }
    reset(q, qd);
  }
  const pin::Model& model = robot_.model;
  robot_.configuration(qv, cfg_);
  // p_k = B(q_k) qd_k (crba fills the upper triangle)
  pin::crba(model, data_, PinArg(cfg_), pin::Convention::LOCAL);
  data_.M.triangularView<Eigen::StrictlyLower>() = data_.M.transpose().triangularView<Eigen::StrictlyLower>();
  p.noalias() = data_.M * qdv;
  // beta_k = tau + C^T qd - G - F,  F = Fv qd + Fs clip(qd / eps, -1, 1)
  pin::computeCoriolisMatrix(model, data_, PinArg(cfg_), PinArg(qdv));
  beta.noalias() = data_.C.transpose() * qdv;
  beta += tauv;
  pin::computeGeneralizedGravity(model, data_, PinArg(cfg_));
  beta -= data_.g;
  for (int i = 0; i < n; ++i) {
    const double s = std::min(std::max(qdv[i] * inv_eps[i], -1.0), 1.0);
    f[i] = s * stat[i] + viscous[i] * qdv[i];
  }
  beta -= f;
  // r_k = (I + dt K)^-1 K [p_k - p_0 - v_k - beta_k dt]
  r_new = p - p0;
  r_new -= v;
  tmp = beta * dt;
  r_new -= tmp;
  r_new.array() *= k_eff.array();
  if (!std::isfinite(r_new.sum())) { bad_sample(); return false; }
  residual_raw = r_new;
  // v_{k+1} = v_k + (beta_k + r_k) dt
  last_rate = beta + r_new;
  tmp = last_rate * dt;
  v += tmp;
  residual = residual_raw - bias;
  // mu_k = (J^T)^+ r_k, damped near singularities
  J_.setZero();
  pin::computeFrameJacobian(model, data_, cfg_, pin::FrameIndex(tcp_), pin::LOCAL_WORLD_ALIGNED, J_);
  const bool damped = pinv_.apply(J_, residual, wrench);
  damping = pinv_.damping;
  s_min = pinv_.s_min;
  status = damped ? OBSERVER_DAMPED : OBSERVER_OK;
  bad_samples = 0;
  cycles += 1;
  return true;
}

}  // namespace leadthrough
