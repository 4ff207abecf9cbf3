// leadthrough._native: the nanobind bindings of the native core. Python adapters
// (leadthrough/robot/native.py, estimation/native.py, guidance/native.py) give these classes the
// interfaces of the Python blocks; arrays are views of the C++ buffers (updated in place,
// like the Python blocks' reused arrays).
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/eigen/dense.h>

#include "alloc_counter.hpp"
#include "guidance.hpp"
#include "observer.hpp"
#include "bind_arrays.hpp"

namespace nb = nanobind;
using namespace nb::literals;
void bind_rows(nb::module_& m);  // bind_rows.cpp
using namespace leadthrough;
using namespace leadthrough::arrays;

void bind_blocks(nb::module_& m);   // bind_blocks.cpp: admittance, joint bounds, references, kinematics


void bind_qp(nb::module_& m);  // bind_qp.cpp
void bind_torque_rows(nb::module_& m);  // bind_torque_rows.cpp: the effort-limit rows of (26), (27)
void bind_stage(nb::module_& m);  // bind_stage.cpp: the motion stage in one call
void bind_supervisor(nb::module_& m);  // bind_supervisor.cpp: the safety supervisor
void bind_controller(nb::module_& m);  // bind_controller.cpp: the whole controller cycle in one call
void bind_plant(nb::module_& m);  // bind_plant.cpp: the simulated robot's servo and MuJoCo steps of a period

namespace {
Out1 view(double* data, std::size_t size, nb::handle owner) { return Out1(data, {size}, owner); }
template <class T> T& self_of(nb::handle h) { return nb::cast<T&>(h); }
}  // namespace

NB_MODULE(_native, m) {
  m.doc() = "The compiled real-time core of leadthrough (issue 15).";
  bind_rows(m);
  bind_blocks(m);

  bind_qp(m);
  bind_torque_rows(m);
  bind_stage(m);
  bind_supervisor(m);
  bind_controller(m);
  bind_plant(m);
  m.def("allocations_counted", &allocations_counted,
        "Heap allocations made inside the native cycles (counting scopes) since the last reset.");
  m.def("reset_allocations_counted", &reset_allocations_counted);
  m.def("_allocate_while_counting", [](int k) {
    // test hook: k allocations inside a counting scope (the counter must see them)
    CountingScope scope;
    for (int i = 0; i < k; ++i) {
      Vec x(16 + i);
      x.setZero();
      double* volatile y = new double[4];
      delete[] y;
    }
  });

  nb::class_<Robot>(m, "Robot")
      .def(nb::init<>())
      .def("add_joint", &Robot::add_joint, "type"_a, "axis"_a, "parent"_a, "placement"_a, "mass"_a,
           "lever"_a, "inertia"_a, "name"_a)
      .def("add_frame", &Robot::add_frame, "name"_a, "parent_joint"_a, "placement"_a)
      .def("finish", &Robot::finish, "armature"_a, "gravity"_a)
      .def_ro("n", &Robot::n)
      .def_prop_ro("nq", [](const Robot& r) { return r.model.nq; });

  nb::class_<MomentumObserver>(m, "MomentumObserver")
      .def(nb::init<const Robot&, double, const Vec&, const Vec&, const Vec&, const Vec&, double, double, int>(),
           "robot"_a, "dt"_a, "gain"_a, "viscous"_a, "static"_a, "velocity_eps"_a, "singular_eps"_a,
           "damping_max"_a, "tcp_frame"_a, nb::keep_alive<1, 2>())
      .def("reset", [](MomentumObserver& o, In1 q, In1 qd) {
             if (q.shape(0) != (std::size_t)o.n || qd.shape(0) != (std::size_t)o.n)
               throw std::invalid_argument("q and qd must have one entry per joint");
             CountingScope scope;
             o.reset(q.data(), qd.data());
           })
      .def("update", [](MomentumObserver& o, In1 q, In1 qd, In1 tau) {
             const std::size_t n = o.n;
             const bool ok = q.shape(0) == n && qd.shape(0) == n && tau.shape(0) == n;
             CountingScope scope;
             return o.update(q.data(), qd.data(), tau.data(), ok);
           })
      .def("hold", [](MomentumObserver& o) { o.update(nullptr, nullptr, nullptr, false); },
           "A sample that could not be read: held (status BAD_INPUT).")
      .def("tare", &MomentumObserver::tare)
      .def("clear_tare", &MomentumObserver::clear_tare)
      .def_ro("status", &MomentumObserver::status)
      .def_ro("damping", &MomentumObserver::damping)
      .def_ro("s_min", &MomentumObserver::s_min)
      .def_ro("bad_samples", &MomentumObserver::bad_samples)
      .def_ro("cycles", &MomentumObserver::cycles)
      .def_ro("tared", &MomentumObserver::tared)
      .def_ro("initialised", &MomentumObserver::initialised)
      .def("view", [](nb::handle h, const std::string& name) {
             auto& o = self_of<MomentumObserver>(h);
             if (name == "wrench") return view(o.wrench.data(), 6, h);
             Vec* v = name == "residual" ? &o.residual : name == "residual_raw" ? &o.residual_raw
                    : name == "bias" ? &o.bias : name == "p0" ? &o.p0 : name == "v" ? &o.v
                    : name == "p" ? &o.p : name == "beta" ? &o.beta : nullptr;
             if (!v) throw std::invalid_argument("no array " + name);
             return view(v->data(), v->size(), h);
           });

  nb::class_<VotingSystem>(m, "VotingSystem")
      .def(nb::init<int, int, int, double, double>(), "buffer"_a, "maj_set"_a, "maj_reset"_a,
           "force_deadband"_a, "moment_deadband"_a)
      .def("reset", &VotingSystem::reset)
      .def("update", [](VotingSystem& v, In1 mu, bool orientation) {
             if (mu.shape(0) != 6) throw std::invalid_argument("mu must have 6 entries");
             CountingScope scope;
             return v.update(mu.data(), orientation);
           })
      .def_ro("majority", &VotingSystem::majority)
      .def_ro("vote", &VotingSystem::vote)
      .def_ro("orientation", &VotingSystem::orientation)
      .def_prop_ro("filled", &VotingSystem::filled)
      .def_prop_ro("counts", [](const VotingSystem& v) {
             return nb::make_tuple(v.counts[0], v.counts[1], v.counts[2]); });

  nb::class_<AxisStateMachine>(m, "AxisStateMachine")
      .def(nb::init<int>(), "max_events"_a = 1024)
      .def("reset", &AxisStateMachine::reset)
      .def("update", [](AxisStateMachine& f, bool enabled, bool orientation, int majority, bool at_rest,
                        double t, int disable_cause) {
             CountingScope scope;
             return f.update(enabled, orientation, majority, at_rest, t, disable_cause);
           })
      .def("pop_events", [](AxisStateMachine& f) {
             nb::list out;
             for (int i = 0; i < f.pending(); ++i) {
               const Transition& e = f.event(i);
               out.append(nb::make_tuple(e.t, e.from_state, e.to_state, e.cause));
             }
             f.clear_events();
             return out;
           })
      .def_ro("state", &AxisStateMachine::state)
      .def_ro("axis", &AxisStateMachine::axis)
      .def_ro("mode", &AxisStateMachine::mode)
      .def_ro("entered_axis", &AxisStateMachine::entered_axis)
      .def("view_n", [](nb::handle h) {
             auto& f = self_of<AxisStateMachine>(h);
             return view(f.n.data(), 6, h);
           });
}
