// Bindings of the admittance filters, the joint bounds, the references, the reference
// kinematics, the axis speed cap and the axis task (admittance.hpp, joint_bounds.hpp,
// references.hpp, kinematics.hpp, axis_speed_cap.hpp, task.hpp). The Python
// adapters (guidance/native.py, motion/native.py) give them the Python blocks' interfaces and
// check the arguments as those do; arrays are views of the C++ buffers, updated in place.
#include <stdexcept>
#include <string>

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>

#include "admittance.hpp"
#include "alloc_counter.hpp"
#include "axis_speed_cap.hpp"
#include "joint_bounds.hpp"
#include "kinematics.hpp"
#include "references.hpp"
#include "task.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using namespace leadthrough;

namespace {
using In = nb::ndarray<const double, nb::c_contig, nb::device::cpu>;
using InInt = nb::ndarray<const int, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using Out = nb::ndarray<nb::numpy, double>;
using Six = nb::ndarray<double, nb::shape<6>, nb::c_contig, nb::device::cpu>;   // a TaskTarget's array, written

// a numpy view of the C++ buffer data (row-major, shape) owned by h
Out view(double* data, std::initializer_list<size_t> shape, nb::handle h) { return Out(data, shape, h); }

// the data of a float64 array of exactly `size` entries (any shape), else a ValueError naming it
const double* entries(const In& a, std::size_t size, const char* name) {
  if (a.size() != size)
    throw std::invalid_argument(std::string(name) + " must have " + std::to_string(size) + " entries, got " +
                                std::to_string(a.size()));
  return a.data();
}
}  // namespace

void bind_blocks(nb::module_& m) {
  // -- guidance/admittance.py ---------------------------------------------------------------
  nb::class_<AdmittanceFilter>(m, "AdmittanceFilter")
      .def(nb::init<double, double, double>(), "mass"_a, "damping"_a, "dt"_a)
      .def("reset", &AdmittanceFilter::reset, "sigma"_a = 0.0)
      .def("update", [](AdmittanceFilter& f, double mu) {
             {
               CountingScope scope;
               f.update(mu);
             }
             return nb::make_tuple(f.sigma, f.sigma_dot);
           })
      .def("overwrite", &AdmittanceFilter::overwrite, "sigma"_a, "sigma_dot"_a)
      .def_ro("mass", &AdmittanceFilter::mass)
      .def_ro("damping", &AdmittanceFilter::damping)
      .def_ro("dt", &AdmittanceFilter::dt)
      .def_ro("sigma", &AdmittanceFilter::sigma)
      .def_ro("sigma_dot", &AdmittanceFilter::sigma_dot)
      .def_ro("sigma_ddot", &AdmittanceFilter::sigma_ddot);

  nb::class_<TranslationAdmittance>(m, "TranslationAdmittance")
      .def(nb::init<double, double, double>(), "mass"_a, "damping"_a, "dt"_a)
      .def("start", [](TranslationAdmittance& a, const In& p0, int axis) {
             a.start(entries(p0, 3, "p0"), axis);
           })
      .def("update", [](TranslationAdmittance& a, double mu) {
             CountingScope scope;
             a.update(mu);
           })
      .def("overwrite_from_position", [](TranslationAdmittance& a, const In& p, const In& v) {
             const double* pp = entries(p, 3, "p_cmd");
             const double* vv = entries(v, 3, "v_cmd");
             CountingScope scope;
             a.overwrite_from_position(pp, vv);
           })
      .def_ro("axis", &TranslationAdmittance::axis)  // -1 before start()
      .def_prop_ro("filter", [](TranslationAdmittance& a) -> AdmittanceFilter& { return a.filter; },
                   nb::rv_policy::reference_internal)
      .def("view", [](nb::handle h, const std::string& name) {
             auto& a = nb::cast<TranslationAdmittance&>(h);
             if (name == "p_ref") return view(a.p_ref.data(), {3}, h);
             if (name == "v_ref") return view(a.v_ref.data(), {3}, h);
             throw std::invalid_argument("no array " + name);
           });

  nb::class_<RotationAdmittance>(m, "RotationAdmittance")
      .def(nb::init<double, double, double>(), "inertia"_a, "damping"_a, "dt"_a)
      .def("start", [](RotationAdmittance& a, const In& R0, int axis) { a.start(entries(R0, 9, "R0"), axis); })
      .def_ro("axis", &RotationAdmittance::axis)  // -1 before start()
      .def("update", [](RotationAdmittance& a, double mu) {
             CountingScope scope;
             a.update(mu);
           })
      .def("overwrite", [](RotationAdmittance& a, double theta, double theta_dot) {
             CountingScope scope;
             a.overwrite(theta, theta_dot);
           })
      .def("overwrite_from_orientation", [](RotationAdmittance& a, const In& R, const In& w) {
             const double* RR = entries(R, 9, "R_cmd");
             const double* ww = entries(w, 3, "omega_cmd");
             CountingScope scope;
             a.overwrite_from_orientation(RR, ww);
           })
      .def_prop_ro("filter", [](RotationAdmittance& a) -> AdmittanceFilter& { return a.filter; },
                   nb::rv_policy::reference_internal)
      .def("view", [](nb::handle h, const std::string& name) {
             auto& a = nb::cast<RotationAdmittance&>(h);
             if (name == "R_ref") return view(a.R_ref.data(), {3, 3}, h);
             if (name == "omega_ref") return view(a.omega_ref.data(), {3}, h);
             throw std::invalid_argument("no array " + name);
           });

  nb::class_<PlainAdmittance6D>(m, "PlainAdmittance6D")
      .def(nb::init<double, double, double, double, double>(), "mass"_a, "damping"_a, "inertia"_a,
           "rot_damping"_a, "dt"_a)
      .def("start", [](PlainAdmittance6D& a, const In& p0, const In& R0) {
             a.start(entries(p0, 3, "p0"), entries(R0, 9, "R0"));
           })
      .def("update", [](PlainAdmittance6D& a, const In& wrench) {
             const double* w = entries(wrench, 6, "wrench");
             CountingScope scope;
             a.update(w);
           })
      .def("overwrite", [](PlainAdmittance6D& a, const In& p, const In& R, const In& twist) {
             const double* pp = entries(p, 3, "p_cmd");
             const double* RR = entries(R, 9, "R_cmd");
             const double* tt = entries(twist, 6, "twist_cmd");
             CountingScope scope;
             a.overwrite(pp, RR, tt);
           })
      .def_ro("dt", &PlainAdmittance6D::dt)
      .def("view", [](nb::handle h, const std::string& name) {
             auto& a = nb::cast<PlainAdmittance6D&>(h);
             if (name == "p_ref") return view(a.p_ref.data(), {3}, h);
             if (name == "R_ref") return view(a.R_ref.data(), {3, 3}, h);
             if (name == "twist_ref") return view(a.twist_ref.data(), {6}, h);
             if (name == "accel") return view(a.accel.data(), {6}, h);
             throw std::invalid_argument("no array " + name);
           });

  // -- motion/joint_bounds.py ---------------------------------------------------------------
  nb::class_<JointAccelerationBounds>(m, "JointAccelerationBounds")
      .def("__init__", [](JointAccelerationBounds* self, const In& q_min, const In& q_max, const In& qd_max,
                          const In& qdd_max, double dt, double margin) {
             const std::size_t n = qd_max.size();
             new (self) JointAccelerationBounds(static_cast<int>(n), entries(q_min, n, "q_min"),
                                                entries(q_max, n, "q_max"), qd_max.data(),
                                                entries(qdd_max, n, "qdd_max"), dt, margin);
           }, "q_min"_a, "q_max"_a, "qd_max"_a, "qdd_max"_a, "dt"_a, "position_margin"_a)
      .def("reset", [](JointAccelerationBounds& b, const In& q) {
             const double* qq = entries(q, b.n, "q");
             CountingScope scope;
             b.reset(qq);
           })
      .def("update", [](JointAccelerationBounds& b, const In& q, const In& qd) {
             const double* qq = entries(q, b.n, "q");
             const double* vv = entries(qd, b.n, "qd");
             CountingScope scope;
             b.update(qq, vv);
           })
      .def_ro("n", &JointAccelerationBounds::n)
      .def_ro("dt", &JointAccelerationBounds::dt)
      .def("view", [](nb::handle h, const std::string& name) {
             auto& b = nb::cast<JointAccelerationBounds&>(h);
             const size_t n = b.n;
             Eigen::VectorXd* v = name == "q_min_inner" ? &b.q_min_inner : name == "q_max_inner" ? &b.q_max_inner
                                : name == "q_lo" ? &b.q_lo : name == "q_hi" ? &b.q_hi
                                : name == "qd_max" ? &b.qd_max : name == "qdd_max" ? &b.qdd_max
                                : name == "lower" ? &b.lower : name == "upper" ? &b.upper : nullptr;
             if (!v) throw std::invalid_argument("no array " + name);
             return view(v->data(), {n}, h);
           });

  // -- motion/references.py -----------------------------------------------------------------
  nb::class_<ReferenceIntegrator>(m, "ReferenceIntegrator")
      .def(nb::init<int, double>(), "n"_a, "dt"_a)
      .def("reset", [](ReferenceIntegrator& r, const In& q, nb::handle qd) {
             const double* qq = entries(q, r.n, "q");
             const double* vv = nullptr;
             In qd_array;
             if (!qd.is_none()) {
               qd_array = nb::cast<In>(qd);
               vv = entries(qd_array, r.n, "qd");
             }
             CountingScope scope;
             r.reset(qq, vv);
           }, "q"_a, "qd"_a.none() = nb::none())
      .def("step", [](ReferenceIntegrator& r, const In& u) {
             const double* uu = entries(u, r.n, "u");
             CountingScope scope;
             r.step(uu);
           })
      .def_ro("n", &ReferenceIntegrator::n)
      .def_ro("dt", &ReferenceIntegrator::dt)
      .def("view", [](nb::handle h, const std::string& name) {
             auto& r = nb::cast<ReferenceIntegrator&>(h);
             Eigen::VectorXd* v = name == "q" ? &r.q : name == "qd" ? &r.qd : name == "u" ? &r.u : nullptr;
             if (!v) throw std::invalid_argument("no array " + name);
             return view(v->data(), {static_cast<size_t>(r.n)}, h);
           });

  // -- motion/kinematics.py -----------------------------------------------------------------
  nb::class_<ReferenceKinematics>(m, "ReferenceKinematics")
      .def("__init__", [](ReferenceKinematics* self, const Robot& robot, int tcp, const In& local, const InInt& joint,
                          const In& support) {
             const std::size_t points = joint.shape(0);
             new (self) ReferenceKinematics(robot, tcp, static_cast<int>(points), entries(local, 3 * points, "points_local"),
                                            joint.data(), entries(support, points * robot.n, "support"));
           }, "robot"_a, "tcp_frame"_a, "points_local"_a, "point_joint"_a, "support"_a, nb::keep_alive<1, 2>())
      .def("update", [](ReferenceKinematics& k, const In& q, const In& qd) {
             const double* qq = entries(q, k.n, "q");
             const double* vv = entries(qd, k.n, "qd");
             CountingScope scope;
             k.update(qq, vv);
           })
      .def_ro("n", &ReferenceKinematics::n)
      .def_ro("points", &ReferenceKinematics::points)
      .def("view", [](nb::handle h, const std::string& name) {
             auto& k = nb::cast<ReferenceKinematics&>(h);
             const size_t n = k.n, e = k.points;
             if (name == "position") return view(k.position.data(), {3}, h);
             if (name == "rotation") return view(k.rotation.data(), {3, 3}, h);
             if (name == "J") return view(k.J.data(), {6, n}, h);
             if (name == "Jdot") return view(k.Jdot.data(), {6, n}, h);
             if (name == "jdot_qd") return view(k.jdot_qd.data(), {6}, h);
             if (name == "twist") return view(k.twist.data(), {6}, h);
             if (name == "segments") return view(k.segments.data(), {e / 2, 2, 3}, h);
             if (name == "segment_jacobians") return view(k.segment_jacobians.data(), {e / 2, 2, 3, n}, h);
             if (name == "q") return view(k.q.data(), {n}, h);
             if (name == "qd") return view(k.qd.data(), {n}, h);
             throw std::invalid_argument("no array " + name);
           });

  // -- motion/axis_speed_cap.py -------------------------------------------------------------
  nb::class_<AxisSpeedCap>(m, "AxisSpeedCap")
      .def("__init__", [](AxisSpeedCap* self, const In& q_min, const In& q_max, const In& qd_max, const In& qdd_max,
                          double dt, double braking_time) {
             const std::size_t n = qd_max.size();
             new (self) AxisSpeedCap(static_cast<int>(n), entries(q_min, n, "q_min"), entries(q_max, n, "q_max"),
                                     qd_max.data(), entries(qdd_max, n, "qdd_max"), dt, braking_time);
           }, "q_min"_a, "q_max"_a, "qd_max"_a, "qdd_max"_a, "dt"_a, "braking_time"_a = 0.2)
      .def("reset", &AxisSpeedCap::reset)
      .def("update", [](AxisSpeedCap& c, const In& J, const In& q, const In& gamma, double sigma, double sigma_dot,
                        double sigma_dot_ref, double deceleration, const In& rows_A, const In& rows_room) {
             const std::size_t n = c.n;
             const double* JJ = entries(J, 6 * n, "J");
             const double* qq = entries(q, n, "q");
             const double* gg = entries(gamma, 6, "gamma");
             int rows = 0;
             const double* A = nullptr;
             const double* room = nullptr;
             if (rows_A.is_valid() && rows_room.is_valid()) {
               rows = static_cast<int>(rows_room.size());
               A = entries(rows_A, rows * n, "rows_A");
               room = rows_room.data();
             }
             CountingScope scope;
             return c.update(JJ, qq, gg, sigma, sigma_dot, sigma_dot_ref, deceleration, rows, A, room);
           }, "J"_a, "q"_a, "gamma"_a, "sigma"_a, "sigma_dot"_a, "sigma_dot_ref"_a, "deceleration"_a,
           "rows_A"_a.none(), "rows_room"_a.none())
      .def_ro("n", &AxisSpeedCap::n)
      .def_ro("dt", &AxisSpeedCap::dt);

  // -- motion/task.py -----------------------------------------------------------------------
  nb::class_<AxisTask>(m, "AxisTask")
      .def(nb::init<>())
      .def("start", [](AxisTask& t, const In& p0, const In& R0, int axis, bool rotational) {
             if (axis < 0 || axis > 2) throw std::invalid_argument("axis must be 0, 1 or 2");
             t.start(entries(p0, 3, "p0"), entries(R0, 9, "R0"), axis, rotational);
           })
      .def("hold", [](AxisTask& t, const In& p, const In& R) { t.hold(entries(p, 3, "p"), entries(R, 9, "R")); })
      .def("fill", [](const AxisTask& t, const In& position, const In& rotation, const In& twist, Six gamma, Six error,
                      Six error_dot, Six feedforward, double sigma, double sigma_dot) {
             const double* p = entries(position, 3, "position");
             const double* R = entries(rotation, 9, "rotation");
             const double* w = entries(twist, 6, "twist");
             CountingScope scope;
             t.fill(p, R, w, TaskArrays{gamma.data(), error.data(), error_dot.data(), feedforward.data()}, sigma,
                    sigma_dot);
           }, "position"_a, "rotation"_a, "twist"_a, "gamma"_a.noconvert(), "error"_a.noconvert(),
           "error_dot"_a.noconvert(), "feedforward"_a.noconvert(), "sigma"_a, "sigma_dot"_a)
      .def_ro("axis", &AxisTask::axis)
      .def_ro("rotational", &AxisTask::rotational)
      .def_ro("active", &AxisTask::active)
      .def("view", [](nb::handle h, const std::string& name) {
             auto& t = nb::cast<AxisTask&>(h);
             if (name == "p0") return view(t.p0.data(), {3}, h);
             if (name == "R0") return view(t.R0.data(), {3, 3}, h);
             throw std::invalid_argument("no array " + name);
           });
  m.def("fill_pose_task", [](const In& position, const In& rotation, const In& twist, Six gamma, Six error,
                             Six error_dot, Six feedforward, const In& p_ref, const In& R_ref, const In& twist_ref,
                             const In& accel_ref) {
          const double* p = entries(position, 3, "position");
          const double* R = entries(rotation, 9, "rotation");
          const double* w = entries(twist, 6, "twist");
          const double* pr = entries(p_ref, 3, "p_ref");
          const double* Rr = entries(R_ref, 9, "R_ref");
          const double* wr = entries(twist_ref, 6, "twist_ref");
          const double* ar = entries(accel_ref, 6, "accel_ref");
          CountingScope scope;
          fill_pose_task(p, R, w, TaskArrays{gamma.data(), error.data(), error_dot.data(), feedforward.data()}, pr, Rr,
                         wr, ar);
        }, "position"_a, "rotation"_a, "twist"_a, "gamma"_a.noconvert(), "error"_a.noconvert(),
        "error_dot"_a.noconvert(), "feedforward"_a.noconvert(), "p_ref"_a, "R_ref"_a, "twist_ref"_a, "accel_ref"_a);
}
