#include "references.hpp"

namespace leadthrough {

ReferenceIntegrator::ReferenceIntegrator(int n_, double dt_) : n(n_), dt(dt_) {
  q.setZero(n);
  qd.setZero(n);
  u.setZero(n);
}

void ReferenceIntegrator::reset(const double* q_, const double* qd_) {
  q = Eigen::Map<const Eigen::VectorXd>(q_, n);
  if (qd_ == nullptr) qd.setZero();
  else qd = Eigen::Map<const Eigen::VectorXd>(qd_, n);
  u.setZero();
}

void ReferenceIntegrator::step(const double* u_) {
  // qd_{k+1} = qd_k + dt u_k (28);  q_{k+1} = q_k + dt qd_k + dt^2/2 u_k (29)
  const double h = 0.5 * dt * dt;
  for (int i = 0; i < n; ++i) {
    const double ui = u_[i];   // u_ may alias u
    u[i] = ui;
    q[i] += dt * qd[i];
    q[i] += h * ui;
    qd[i] += dt * ui;
  }
}

}  // namespace leadthrough
