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

// DaqpBackend of backends.py: per attempt, what daqp.solve runs (daqp_quadprog: the working set
// from the warm start's multipliers, the LDP of the QP, DAQP's active-set solve), but on one
// DAQP workspace set up once for (n, max_rows) in an arena and kept: each attempt re-forms the
// LDP with daqp_update_ldp and solves with daqp_solve, without allocating, zeroing and freeing a
// workspace, and keeps the factor R^-1 of H when H is the one it was formed from (the same
// bits, no proximal regularisation); the same settings, status map, verification and
// warm-start rule (warm-started attempt not OPTIMAL: repeated cold). The answers are bitwise
// those of daqp_quadprog on the 22,500 recorded QPs of the shoot-out (bench/qp_shootout.py);
// in general an LDP formed on a kept R^-1 can round differently from one formed on a fresh
// factorisation (seen: 5e-16 in x), well within the 1e-9 the back ends are held to.
class DaqpBackend {
 public:
  DaqpBackend(int n, int max_rows);
  const int n, max_rows;  // the largest problem the arena holds
  ~DaqpBackend();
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
  std::size_t arena_kept_ = 0;  // bytes of the arena the kept workspace holds
  std::vector<int> sense_;
  std::vector<double> lam_;
  DAQPWorkspace work_{};        // allocated once in arena_ (the constructor)
  std::vector<double> H_formed_;  // the H that work_'s R^-1 is formed from
  int n_formed_ = -1;             // the n of H_formed_
  bool R_valid_ = false;          // work_'s R^-1 is that of H_formed_
};

}  // namespace leadthrough
