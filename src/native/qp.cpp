#include "qp.hpp"

extern "C" {
#include "utils.h"  // DAQP 0.11: daqp_update_ldp (the workspace update of its API)
}

#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <algorithm>
#include <limits>
#include <stdexcept>
#include <string>

#define LEADTHROUGH_DAQP_ARENA_IMPL
#include "daqp_arena.h"

namespace {

// The arena of the solve in progress on this thread: a bump allocator, emptied per attempt.
struct Arena {
  unsigned char* begin = nullptr;
  std::size_t size = 0, used = 0;
};
thread_local Arena* current_arena = nullptr;

constexpr std::size_t kAlign = 16;

}  // namespace

extern "C" void* leadthrough_daqp_malloc(std::size_t size) {
  Arena* arena = current_arena;
  if (arena != nullptr) {
    const std::size_t start = (arena->used + kAlign - 1) & ~(kAlign - 1);
    if (start + size <= arena->size) {
      arena->used = start + size;
      return arena->begin + start;
    }
  }
  return malloc(size);  // (wrapped: counted) outside a solve, or the arena is too small
}

extern "C" void* leadthrough_daqp_calloc(std::size_t count, std::size_t size) {
  void* p = leadthrough_daqp_malloc(count * size);
  if (p != nullptr) std::memset(p, 0, count * size);
  return p;
}

extern "C" void leadthrough_daqp_free(void* ptr) {
  const Arena* arena = current_arena;
  const auto* p = static_cast<unsigned char*>(ptr);
  if (arena != nullptr && p >= arena->begin && p < arena->begin + arena->size) return;
  free(ptr);
}

namespace leadthrough {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

QP::QP(int n_, int max_rows_)
    : n(n_), max_rows(max_rows_), m(max_rows_), H((std::size_t)n_ * n_, 0.0), g(n_, 0.0),
      A((std::size_t)max_rows_ * n_, 0.0), bl(n_ + max_rows_, -kInf), bu(n_ + max_rows_, kInf) {}

void QP::set_rows(int rows) { m = rows; }

double QP::objective(const double* x) const {
  // 0.5 x^T (H x) + g^T x, as problem.py
  double quad = 0.0, lin = 0.0;
  for (int i = 0; i < n; ++i) {
    double hx = 0.0;
    for (int j = 0; j < n; ++j) hx += H[(std::size_t)i * n + j] * x[j];
    quad += x[i] * hx;
    lin += g[i] * x[i];
  }
  return 0.5 * quad + lin;
}

namespace {
inline double nan_max(double a, double b) {  // np.maximum: nan wins
  if (std::isnan(a) || std::isnan(b)) return kNaN;
  return a > b ? a : b;
}
}  // namespace

double constraint_violation(const QPView& qp, const double* x) {
  const int n = qp.n;
  double v = -kInf;
  for (int j = 0; j < n; ++j) v = nan_max(v, nan_max(qp.bl[j] - x[j], x[j] - qp.bu[j]));
  for (int i = 0; i < qp.m; ++i) {
    const double* a = qp.A + (std::size_t)i * n;
    double z = 0.0;
    for (int j = 0; j < n; ++j) z += a[j] * x[j];
    v = nan_max(v, nan_max(qp.bl[n + i] - z, z - qp.bu[n + i]));
  }
  return v < 0.0 ? 0.0 : v;  // keeps nan
}

QPSolution::QPSolution(int n_, int max_rows) : x(n_, kNaN), dual(n_ + max_rows, 0.0), n(n_) {}

namespace {
// backends.py _DAQP_STATUS
QPStatus daqp_status(int exitflag) {
  switch (exitflag) {
    case 1: return QP_OPTIMAL;
    case -1: return QP_INFEASIBLE;
    case -3: return QP_UNBOUNDED;
    case -4: case -7: return QP_ITERATION_LIMIT;
    default: return QP_NUMERICAL_ERROR;
  }
}

// bytes of the workspace daqp_quadprog sets up for n variables and m constraints (n of them
// simple bounds): allocate_daqp_workspace + allocate_daqp_ldp, each block aligned, doubled (the
// kept workspace, and room for whatever an attempt might allocate on top of it)
std::size_t arena_bytes(int n, int m) {
  const std::size_t d = sizeof(double), i = sizeof(int), N = n + 1;
  std::size_t bytes = 5 * N * d + N * i + N * (N + 1) / 2 * d + 2 * (std::size_t)n * d + (std::size_t)n * i
                      + (std::size_t)m * (4 * d + i) + (std::size_t)n * m * d + N * n / 2 * d + (std::size_t)n * d;
  bytes += 32 * kAlign;
  return 2 * bytes;
}
}  // namespace

DaqpBackend::DaqpBackend(int n, int max_rows)
    : n(n), max_rows(max_rows), arena_(arena_bytes(n, n + max_rows) / sizeof(double) + 1), sense_(n + max_rows, 0),
      lam_(n + max_rows, 0.0), H_formed_((std::size_t)n * n, 0.0) {
  daqp_default_settings(&settings);
  // backends.py DaqpBackend._SETTINGS (the ones that differ from DAQP's defaults)
  settings.primal_tol = 1e-10;
  settings.dual_tol = 1e-12;
  settings.zero_tol = 1e-11;
  settings.pivot_tol = 1e-8;
  settings.sing_tol = 1e-14;
  settings.iter_limit = 1000;
  settings.cycle_tol = 10;
  settings.eps_prox = -1e-3;
  settings.eta_prox = 1e-12;
  settings.eq_reduction = DAQP_EQ_REDUCTION_OFF;
  settings.time_limit = 0.0;
  // the workspace setup_daqp_main allocates for (n, n + max_rows), in the arena, once:
  // allocate_daqp_workspace (iterates, working set, LDL factors) and allocate_daqp_ldp
  // (R^-1, v, M, scaling, d, sense), as setup_daqp_main / setup_daqp_ldp call them
  Arena arena{reinterpret_cast<unsigned char*>(arena_.data()), arena_.size() * sizeof(double), 0};
  current_arena = &arena;
  work_.settings = &settings;
  allocate_daqp_workspace(&work_, n, 0);
  allocate_daqp_ldp(&work_, n, n + max_rows, n, 1, 1);
  current_arena = nullptr;
  arena_kept_ = arena.used;
}

DaqpBackend::~DaqpBackend() {
  // everything DAQP allocated lies in arena_ (its free of them is a no-op): nothing to free
}

void DaqpBackend::solve(const QP& qp, const QPSolution* warm, QPSolution& out) {
  // QPBackend.solve
  if (warm == nullptr || !warm->ok() || warm->m != qp.m || warm->n != qp.n) {
    attempt(view_of(qp), nullptr, out);
    return;
  }
  attempt(view_of(qp), warm->dual.data(), out);
  if (out.ok()) return;
  const double first_time = out.solve_time;
  const int first_iterations = out.iterations;
  attempt(view_of(qp), nullptr, out);
  out.solve_time += first_time;
  if (first_iterations >= 0 && out.iterations >= 0) out.iterations += first_iterations;
}

void DaqpBackend::attempt(const QPView& qp, const double* warm_dual, QPSolution& out) {
  if (qp.n < 1 || qp.n > this->n || qp.m < 0 || qp.m > max_rows)  // the kept workspace's size
    throw std::length_error("DaqpBackend.attempt: the QP has n = " + std::to_string(qp.n) + ", m = " +
                            std::to_string(qp.m) + "; allowed: 1 <= n <= " + std::to_string(this->n) +
                            ", 0 <= m <= " + std::to_string(max_rows));
  const int n = qp.n, m = qp.n + qp.m;
  // daqp.solve: sense all zeros (a copy, marked by the warm start's multipliers)
  std::fill(sense_.begin(), sense_.begin() + m, 0);
  std::fill(out.x.begin(), out.x.end(), kNaN);  // what a failed setup leaves (daqp.solve: np.empty)
  std::fill(lam_.begin(), lam_.begin() + m, 0.0);
  DAQPProblem problem = {n, m, n, const_cast<double*>(qp.H), const_cast<double*>(qp.g),
                         qp.m ? const_cast<double*>(qp.A) : nullptr, const_cast<double*>(qp.bu),
                         const_cast<double*>(qp.bl), sense_.data(), nullptr, 0, 0};
  DAQPResult res = {out.x.data(), lam_.data(), 0, 0, 0, 0, 0, 0, 0};
  // R^-1 is kept if H is the H it was formed from and DAQP did not regularise it (a proximal
  // solve scales R^-1 in place); the rest of the LDP (v, M, d, the working set) is re-formed
  const std::size_t nn = (std::size_t)n * n;
  const bool keep_R = R_valid_ && n == n_formed_ && work_.n_prox == 0 && std::equal(qp.H, qp.H + nn, H_formed_.begin());
  // what setup_daqp_main forms (the sense, R^-1, v, M, d; the unconstrained optimum first);
  // not DAQP_UPDATE_eliminate: eq_reduction is OFF (the constructor), which the kept workspace
  // needs (an elimination would allocate blocks of its own and keep them across attempts)
  int mask = DAQP_UPDATE_M | DAQP_UPDATE_v | DAQP_UPDATE_d | DAQP_UPDATE_sense | DAQP_UPDATE_unconstrained;
  if (!keep_R) mask |= DAQP_UPDATE_Rinv;
  // anything DAQP allocates during the attempt goes on top of the kept workspace (freed with it)
  Arena arena{reinterpret_cast<unsigned char*>(arena_.data()), arena_.size() * sizeof(double), arena_kept_};
  current_arena = &arena;
  const auto t0 = std::chrono::steady_clock::now();
  if (warm_dual != nullptr) daqp_dual_init_active(&problem, const_cast<double*>(warm_dual));
  // the iterate a fresh workspace starts from (allocate_daqp_workspace: calloc)
  std::fill(work_.u, work_.u + n, 0.0);
  const int setup_flag = daqp_update_ldp(mask, &work_, &problem);
  res.exitflag = setup_flag;
  if (setup_flag >= 0) daqp_solve(&res, &work_);
  const auto t1 = std::chrono::steady_clock::now();
  current_arena = nullptr;
  if (setup_flag >= 0 && !keep_R) {
    std::copy(qp.H, qp.H + nn, H_formed_.begin());
    n_formed_ = n;
  }
  R_valid_ = setup_flag >= 0;  // a failed update is redone in full
  out.solve_time = std::chrono::duration<double>(t1 - t0).count();
  out.m = qp.m;
  out.raw_status = res.exitflag;
  out.iterations = res.iter;
  std::copy(lam_.begin(), lam_.begin() + m, out.dual.begin());
  // QPBackend._finish
  QPStatus status = daqp_status(res.exitflag);
  double objective = res.fval;
  out.verified = false;
  if (status == QP_OPTIMAL) {
    if (!std::isfinite(objective)) {
      status = QP_NUMERICAL_ERROR;
    } else if (verify) {
      out.violation = constraint_violation(qp, out.x.data());
      out.verified = true;
      if (!(out.violation <= feasibility_tol)) status = QP_NUMERICAL_ERROR;
    }
  }
  if (status != QP_OPTIMAL) objective = kNaN;
  out.status = status;
  out.objective = objective;
}

}  // namespace leadthrough
