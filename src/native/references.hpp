// Joint references for the servo, eqs. (28), (29): the native twin of
// leadthrough/motion/references.py. No allocation after construction.
#pragma once
#include <Eigen/Core>

namespace leadthrough {

class ReferenceIntegrator {
 public:
  ReferenceIntegrator(int n, double dt);
  void reset(const double* q, const double* qd);   // qd == nullptr: at rest
  void step(const double* u);

  int n;
  double dt;
  Eigen::VectorXd q, qd, u;
};

}  // namespace leadthrough
