// Bindings of the QPs (qp.hpp, motion_qps.hpp). Python adapters: leadthrough/qp/native.py
// (the DAQP backend, a QP over C++ storage) and leadthrough/motion/native_qp.py (the four QPs).
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>

#include <algorithm>
#include <optional>
#include <stdexcept>
#include <string>

#include "alloc_counter.hpp"
#include "motion_qps.hpp"
#include "qp.hpp"
#include "bind_arrays.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using namespace leadthrough;
using namespace leadthrough::arrays;

namespace {
using Rows = std::optional<In2>;
using Limits = std::optional<In1>;

Out1 view1(double* data, std::size_t size, nb::handle owner) { return Out1(data, {size}, owner); }
Out2 view2(double* data, std::size_t rows, std::size_t cols, nb::handle owner) {
  return Out2(data, {rows, cols}, owner);
}

void need_size(const In1& a, std::size_t size, const char* name) {
  if (a.shape(0) != size)
    throw std::invalid_argument(std::string(name) + " must have " + std::to_string(size) + " entries, got " +
                                std::to_string(a.shape(0)));
}
void need_shape(const In2& a, std::size_t rows, std::size_t cols, const char* name) {
  if (a.shape(0) != rows || a.shape(1) != cols)
    throw std::invalid_argument(std::string(name) + " must have shape (" + std::to_string(rows) + ", " +
                                std::to_string(cols) + ")");
}

// obstacle rows (m_obs, n) and their limits (m_obs,): both or neither
int obstacle_rows(const Rows& A, const Limits& b, int n, int max_rows) {
  if (!A.has_value() && !b.has_value()) return 0;
  need(A.has_value() && b.has_value(), "obstacle_A and obstacle_b must both be given or both be None");
  const std::size_t m = A->shape(0);
  need_shape(*A, m, n, "obstacle_A");
  need_size(*b, m, "obstacle_b");
  need((int)m <= max_rows, "more obstacle rows than max_obstacle_rows");
  return (int)m;
}
const double* data_or_null(const Rows& a) { return a.has_value() ? a->data() : nullptr; }
const double* data_or_null(const Limits& a) { return a.has_value() ? a->data() : nullptr; }

// a numpy array owning a copy of data[0:n] (outside the counted cycle: the adapters' results)
Out1 copied(const double* data, std::size_t n) {
  double* out = new double[n];
  std::copy(data, data + n, out);
  nb::capsule owner(out, [](void* p) noexcept { delete[] static_cast<double*>(p); });
  return Out1(out, {n}, owner);
}

// (x, dual, status, objective, iterations, solve_time, violation or None, raw_status): copies
nb::tuple fields(const QPSolution& s) {
  nb::object violation = s.verified ? nb::object(nb::float_(s.violation)) : nb::none();
  return nb::make_tuple(copied(s.x.data(), s.x.size()), copied(s.dual.data(), (std::size_t)(s.n + s.m)),
                        (int)s.status, s.objective, s.iterations, s.solve_time, violation, s.raw_status);
}

void check_qp(const QP& qp, int n, int max_rows, const char* who) {
  if (qp.n != n || qp.max_rows > max_rows)
    throw std::invalid_argument(std::string(who) + ": the QP must have n = " + std::to_string(n) +
                                " and max_rows <= " + std::to_string(max_rows));
}
}  // namespace

void bind_qp(nb::module_& m) {
  nb::class_<QP>(m, "QP")
      .def(nb::init<int, int>(), "n"_a, "max_rows"_a)
      .def_ro("n", &QP::n)
      .def_ro("max_rows", &QP::max_rows)
      .def_prop_ro("m", [](const QP& q) { return q.m; })
      .def("set_rows", [](QP& q, int rows) {
             need(0 <= rows && rows <= q.max_rows, "rows must be in [0, max_rows]");
             q.set_rows(rows);
           })
      .def("view_H", [](nb::handle h) { auto& q = nb::cast<QP&>(h); return view2(q.H.data(), q.n, q.n, h); })
      .def("view_g", [](nb::handle h) { auto& q = nb::cast<QP&>(h); return view1(q.g.data(), q.n, h); })
      .def("view_A", [](nb::handle h) {
             auto& q = nb::cast<QP&>(h);
             return view2(q.A.data(), q.max_rows, q.n, h);
           })
      .def("view_bl", [](nb::handle h) { auto& q = nb::cast<QP&>(h); return view1(q.bl.data(), q.bl.size(), h); })
      .def("view_bu", [](nb::handle h) { auto& q = nb::cast<QP&>(h); return view1(q.bu.data(), q.bu.size(), h); });

  nb::class_<QPSolution>(m, "QPSolution")
      .def(nb::init<int, int>(), "n"_a, "max_rows"_a)
      .def("fields", &fields);

  nb::class_<DaqpBackend>(m, "DaqpBackend")
      .def(nb::init<int, int>(), "n"_a, "max_rows"_a)
      .def_ro("n", &DaqpBackend::n)
      .def_ro("max_rows", &DaqpBackend::max_rows)
      .def_rw("verify", &DaqpBackend::verify)
      .def_rw("feasibility_tol", &DaqpBackend::feasibility_tol)
      .def("solve", [](DaqpBackend& b, const QP& qp, const QPSolution* warm, QPSolution& out) {
             check_qp(qp, b.n, b.max_rows, "DaqpBackend.solve");
             need(out.n == qp.n && (int)out.dual.size() >= qp.n + qp.m, "out is too small for the QP");
             CountingScope scope;
             b.solve(qp, warm, out);
           }, "qp"_a, "warm"_a.none(), "out"_a)
      // one daqp.solve on a Python QP's arrays (bounds first: bl = [x_lower, lower])
      .def("attempt", [](DaqpBackend& b, In2 H, In1 g, In2 A, In1 bu, In1 bl, Limits warm_dual, QPSolution& out) {
             const std::size_t n = g.shape(0), rows = A.shape(0);
             need(n == (std::size_t)b.n && (int)rows <= b.max_rows, "the QP is larger than the backend's arena");
             need_shape(H, n, n, "H");
             need(rows == 0 || A.shape(1) == n, "A must have n columns");
             need_size(bu, n + rows, "bu");
             need_size(bl, n + rows, "bl");
             if (warm_dual.has_value()) need_size(*warm_dual, n + rows, "warm_dual");
             need(out.n == (int)n && out.dual.size() >= n + rows, "out is too small for the QP");
             const QPView v{(int)n, (int)rows, H.data(), g.data(), rows ? A.data() : nullptr, bl.data(), bu.data()};
             CountingScope scope;
             b.attempt(v, data_or_null(warm_dual), out);
           }, "H"_a, "g"_a, "A"_a, "bu"_a, "bl"_a, "warm_dual"_a.none(), "out"_a);

  nb::class_<MotionQP>(m, "MotionQP")
      .def("__init__", [](MotionQP* self, int n, double dt, double kp, double kd, double wp, double wv, double a_max,
                          double alpha_max, double v_max, double w_max, int max_obstacle_rows) {
             new (self) MotionQP(n, dt, MotionQPConfig{kp, kd, wp, wv, a_max, alpha_max, v_max, w_max},
                                 max_obstacle_rows);
           }, "n"_a, "dt"_a, "clik_kp"_a, "clik_kd"_a, "weight_position"_a, "weight_velocity"_a,
           "task_acceleration"_a, "task_angular_acceleration"_a, "v_max"_a, "w_max"_a, "max_obstacle_rows"_a)
      .def_prop_ro("qp", [](MotionQP& q) -> QP& { return q.qp; }, nb::rv_policy::reference_internal)
      .def("view_J_next", [](nb::handle h) {
             auto& q = nb::cast<MotionQP&>(h);
             return view2(q.J_next.data(), 6, q.n, h);
           })
      .def("view_rhs", [](nb::handle h) { auto& q = nb::cast<MotionQP&>(h); return view1(q.rhs, 6, h); })
      .def("reset_warm_start", &MotionQP::reset_warm_start)
      .def("build", [](MotionQP& q, In2 J, In2 Jdot, In1 jdot_qd, In1 twist, In1 qd, In1 u_lower, In1 u_upper,
                       In1 gamma, In1 error, In1 error_dot, In1 feedforward, bool rotational, double sigma,
                       double sigma_dot, double sigma_ref, double sigma_dot_ref, Rows obstacle_A,
                       Limits obstacle_b, double cap) {
             const std::size_t n = q.n;
             need_shape(J, 6, n, "J");
             need_shape(Jdot, 6, n, "Jdot");
             for (const In1* a : {&jdot_qd, &twist, &gamma, &error, &error_dot, &feedforward})
               need_size(*a, 6, "the task and twist vectors");
             for (const In1* a : {&qd, &u_lower, &u_upper}) need_size(*a, n, "qd, u_lower and u_upper");
             const int m_obs = obstacle_rows(obstacle_A, obstacle_b, q.n, q.max_obstacle_rows);
             const KinematicsView kin{J.data(), Jdot.data(), jdot_qd.data(), twist.data()};
             const TaskTargetView task{gamma.data(), error.data(), error_dot.data(), feedforward.data(),
                                       rotational, sigma, sigma_dot, sigma_ref, sigma_dot_ref};
             CountingScope scope;
             q.build(kin, qd.data(), u_lower.data(), u_upper.data(), task, data_or_null(obstacle_A),
                     data_or_null(obstacle_b), m_obs, cap);
           })
      .def("solve", [](MotionQP& q) -> const QPSolution& {
             CountingScope scope;
             return q.solve();
           }, nb::rv_policy::reference_internal);

  nb::class_<RelaxedMotionQP>(m, "RelaxedMotionQP")
      .def(nb::init<int, int>(), "n"_a, "max_rows"_a)
      .def_prop_ro("qp", [](RelaxedMotionQP& r) -> QP& { return r.qp; }, nb::rv_policy::reference_internal)
      .def_prop_ro("first_qp", [](RelaxedMotionQP& r) -> QP& { return r.first_qp; }, nb::rv_policy::reference_internal)
      .def_prop_ro("first", [](RelaxedMotionQP& r) -> const QPSolution& { return r.first(); },
                   nb::rv_policy::reference_internal)
      .def_prop_ro("second", [](RelaxedMotionQP& r) -> const QPSolution& { return r.second(); },
                   nb::rv_policy::reference_internal)
      .def_ro("solved_second", &RelaxedMotionQP::solved_second)
      .def("solve", [](RelaxedMotionQP& r, const QP& strict) {
             need(strict.n == r.n + 1 && strict.m <= r.qp.max_rows, "strict must be the motion QP (n + 1 variables)");
             CountingScope scope;
             r.solve(strict);
           }, "strict"_a);

  nb::class_<BrakingQP>(m, "BrakingQP")
      .def(nb::init<int, double, int>(), "n"_a, "dt"_a, "max_obstacle_rows"_a)
      .def_prop_ro("qp", [](BrakingQP& b) -> QP& { return b.qp; }, nb::rv_policy::reference_internal)
      .def_ro("attempts", &BrakingQP::attempts)
      .def("attempt_qp", &BrakingQP::attempt_qp, nb::rv_policy::reference_internal)
      .def("attempt_solution", &BrakingQP::attempt_solution, nb::rv_policy::reference_internal)
      .def("solve", [](BrakingQP& b, In1 qd, In1 u_lower, In1 u_upper, Rows obstacle_A, Limits obstacle_b,
                       nb::ndarray<double, nb::ndim<1>, nb::c_contig, nb::device::cpu> out) {
             const std::size_t n = b.n;
             for (const In1* a : {&qd, &u_lower, &u_upper}) need_size(*a, n, "qd, u_lower and u_upper");
             need(out.shape(0) == n, "out must have n entries");
             const int m_obs = obstacle_rows(obstacle_A, obstacle_b, b.n, b.qp.max_rows);
             CountingScope scope;
             return b.solve(qd.data(), u_lower.data(), u_upper.data(), data_or_null(obstacle_A),
                            data_or_null(obstacle_b), m_obs, out.data());
           });

  nb::class_<RedundancyQP>(m, "RedundancyQP")
      .def(nb::init<int, double, int>(), "n"_a, "dt"_a, "max_obstacle_rows"_a)
      .def_prop_ro("qp", [](RedundancyQP& r) -> QP& { return r.qp; }, nb::rv_policy::reference_internal)
      .def("set_rest_posture", [](RedundancyQP& r, Limits q_rest, double gain) {
             if (q_rest.has_value()) need_size(*q_rest, r.n, "q_rest");
             r.set_rest_posture(data_or_null(q_rest), gain);
           }, "q_rest"_a.none(), "gain"_a)
      .def("set_pull_scale", &RedundancyQP::set_pull_scale, "scale"_a)
      .def_ro("pull_scale", &RedundancyQP::pull_scale)
      .def("reset_warm_start", &RedundancyQP::reset_warm_start)
      .def("solve", [](RedundancyQP& r, In2 J_next, In1 q, In1 qd, In1 u0, In1 u_lower, In1 u_upper, Rows obstacle_A,
                       Limits obstacle_b) -> const QPSolution& {
             const std::size_t n = r.n;
             need_shape(J_next, 6, n, "J_next");
             for (const In1* a : {&q, &qd, &u0, &u_lower, &u_upper}) need_size(*a, n, "q, qd, u0, u_lower and u_upper");
             const int m_obs = obstacle_rows(obstacle_A, obstacle_b, r.n, r.qp.max_rows - 6 - r.n);
             CountingScope scope;
             return r.solve(J_next.data(), q.data(), qd.data(), u0.data(), u_lower.data(), u_upper.data(),
                            data_or_null(obstacle_A), data_or_null(obstacle_b), m_obs);
           }, nb::rv_policy::reference_internal);
}
