// The QP data, its solution and the DAQP backend: leadthrough/qp/problem.py and the "daqp"
// backend of leadthrough/qp/backends.py, in preallocated storage (nothing allocates after
// construction).
#pragma once
#include <vector>

extern "C" {
#include "api.h"  // DAQP 0.11 (cmake/daqp.cmake)
}

namespace leadthrough {

// the values of leadthrough.qp.QPStatus, in its order
enum QPStatus : int { QP_OPTIMAL = 0, QP_INFEASIBLE, QP_UNBOUNDED, QP_ITERATION_LIMIT, QP_NUMERICAL_ERROR };

// min 1/2 x^T H x + g^T x  s.t.  lower <= A x <= upper,  x_lower <= x <= x_upper.
// H (n, n) and A (max_rows, n) row-major; bl = [x_lower, lower], bu = [x_upper, upper] (bounds
// first, the layout DAQP takes); the first m rows are in use.
struct QP {
  QP(int n, int max_rows);
  int n, max_rows, m;
  std::vector<double> H, g, A, bl, bu;
  double* a(int row) { return A.data() + (std::size_t)row * n; }
  const double* a(int row) const { return A.data() + (std::size_t)row * n; }
  double* x_lower() { return bl.data(); }
  double* x_upper() { return bu.data(); }
  double* lower() { return bl.data() + n; }
  double* upper() { return bu.data() + n; }
  void set_rows(int rows);  // 0 <= rows <= max_rows (checked by the bindings)
  double objective(const double* x) const;
};

// the data of a QP in that layout, owned elsewhere (a QP, or the numpy arrays of a Python QP)
struct QPView {
  int n, m;
  const double *H, *g, *A, *bl, *bu;  // A (m, n) row-major; bl, bu (n + m)
};
inline QPView view_of(const QP& qp) { return {qp.n, qp.m, qp.H.data(), qp.g.data(), qp.A.data(), qp.bl.data(), qp.bu.data()}; }

// largest violation of a row or bound by x (0 if feasible, nan if anything is nan)
double constraint_violation(const QPView& qp, const double* x);

struct QPSolution {
  QPSolution(int n, int max_rows);
  std::vector<double> x, dual;  // x (n); dual (n + m) valid, storage n + max_rows
  int n, m = 0;                 // m: the rows of the problem solved
  QPStatus status = QP_NUMERICAL_ERROR;
  double objective = 0.0, solve_time = 0.0, violation = 0.0;
  int iterations = -1, raw_status = 0;  // raw_status: DAQP's exitflag
  bool verified = false;                // violation was computed
  bool ok() const { return status == QP_OPTIMAL; }
};

// DaqpBackend of backends.py: one stateless daqp_quadprog per attempt (what daqp.solve runs),
// its workspace in an arena sized once for (n, max_rows); the same settings, status map,
// verification and warm-start rule (warm-started attempt not OPTIMAL: repeated cold).
class DaqpBackend {
 public:
  DaqpBackend(int n, int max_rows);
  const int n, max_rows;  // the largest problem the arena holds
  DaqpBackend(const DaqpBackend&) = delete;
  DaqpBackend& operator=(const DaqpBackend&) = delete;
  // warm: a previous solution or nullptr; used only if OPTIMAL and of the same n and n + m
  void solve(const QP& qp, const QPSolution* warm, QPSolution& out);
  // one daqp.solve: warm_dual (n + m) the previous multipliers, or nullptr (cold)
  void attempt(const QPView& qp, const double* warm_dual, QPSolution& out);
  DAQPSettings settings;
  bool verify = true;
  double feasibility_tol = 1e-9;

 private:
  std::vector<double> arena_;  // doubles: 8-byte alignment for every block
  std::vector<int> sense_;
  std::vector<double> lam_;
};

}  // namespace leadthrough
