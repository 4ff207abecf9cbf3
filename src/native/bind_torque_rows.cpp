// Bindings of the effort-limit rows (torque_rows.cpp): leadthrough/motion/torque_rows.py's
// NativeTorqueRows gives them the interface of TorqueRows and attaches them to the native
// motion and redundancy QPs.
#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include "alloc_counter.hpp"
#include "bind_arrays.hpp"
#include "motion_qps.hpp"
#include "torque_rows.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using namespace leadthrough;
using namespace leadthrough::arrays;

void bind_torque_rows(nb::module_& m) {
  nb::class_<TorqueRows>(m, "TorqueRows")
      .def("__init__", [](TorqueRows* self, const Robot& robot, const Vec& tau_max, double margin, const Vec& viscous,
                          const Vec& stat, const Vec& velocity_eps, In1 residual) {
             need(residual.shape(0) == (std::size_t)robot.n, "residual must have one entry per joint");
             new (self) TorqueRows(robot, tau_max, margin, viscous, stat, velocity_eps, residual.data());
           }, "robot"_a, "tau_max"_a, "margin"_a, "viscous"_a, "static"_a, "velocity_eps"_a, "residual"_a,
           nb::keep_alive<1, 2>(), nb::keep_alive<1, 8>())
      .def_ro("n", &TorqueRows::n)
      .def_rw("held", &TorqueRows::held)
      .def("view_A", [](nb::handle h) {
             auto& t = nb::cast<TorqueRows&>(h);
             return Out2(t.A.data(), {(std::size_t)t.n, (std::size_t)t.n}, h);
           })
      .def("view_lower", [](nb::handle h) {
             auto& t = nb::cast<TorqueRows&>(h);
             return Out1(t.lower.data(), {(std::size_t)t.n}, h);
           })
      .def("view_upper", [](nb::handle h) {
             auto& t = nb::cast<TorqueRows&>(h);
             return Out1(t.upper.data(), {(std::size_t)t.n}, h);
           })
      .def("update", [](TorqueRows& t, In1 q, In1 qd, In1 u_lower, In1 u_upper) {
             for (const In1* a : {&q, &qd, &u_lower, &u_upper})
               need(a->shape(0) == (std::size_t)t.n, "q, qd, u_lower and u_upper must have n entries");
             CountingScope scope;
             return t.update(q.data(), qd.data(), u_lower.data(), u_upper.data());
           }, "q"_a, "qd"_a, "u_lower"_a, "u_upper"_a);
  // the rows evaluated at q_ref (the references' position, updated in place) in every build of
  // (26), and kept by (27) while held (the Python adapter keeps rows and q_ref alive)
  m.def("attach_torque_rows", [](MotionQP& qp, TorqueRows& rows, In1 q_ref, RedundancyQP* redundancy) {
         need(rows.n == qp.n && q_ref.shape(0) == (std::size_t)qp.n, "the rows and q_ref must have the QP's n");
         qp.attach_torque_rows(&rows, q_ref.data());
         if (redundancy != nullptr) redundancy->torque_rows = &rows;
       }, "qp"_a, "rows"_a, "q_ref"_a, "redundancy"_a.none());
}
