// Bindings of the fused controller cycle (controller.hpp). Python side:
// leadthrough/controller/controller.py (LeadThroughController.step makes one call of
// Controller.step) and leadthrough/controller/native.py (NativeCommand, NativeMeasurement read
// the buffers and scalars below).
//
// step takes only what needs no conversion (a float time, float64 vectors of n entries, C order)
// and raises TypeError for anything else: the Python side then does the supervisor's type
// check (NativeSupervisor: malformed -> step_malformed, or a conversion of well-formed arrays).
#include <mcheck.h>

#include <optional>
#include <stdexcept>
#include <string>

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>

#include "alloc_counter.hpp"
#include "bind_arrays.hpp"
#include "controller.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using namespace leadthrough;
using namespace leadthrough::arrays;

namespace {
using Two = nb::ndarray<const double, nb::shape<2>, nb::c_contig, nb::device::cpu>;


template <class Get, class Put>
void scalar(nb::class_<Controller>& c, const char* name, Get get, Put put) {
  c.def_prop_rw(name, get, put);
}
}  // namespace

void bind_controller(nb::module_& m) {
  nb::class_<Controller> c(m, "Controller");
  c.def("__init__",
        [](Controller* self, MomentumObserver& observer, VotingSystem& voting, AxisStateMachine& fsm,
           TranslationAdmittance& translation, RotationAdmittance& rotation, PlainAdmittance6D& plain, AxisTask& task,
           MotionStage& stage, Supervisor& supervisor, In1 qd_max, double dt, bool accurate, Two twist_limit,
           Two accel_limit, Two rest_speed, Two deadband) {
          const int n = stage.n;
          const std::string joints = " must have n = " + std::to_string(n) + " joints (the stage's)";
          need(observer.n == n, "observer" + joints);
          need(supervisor.n == n, "supervisor" + joints);
          need(qd_max.shape(0) == static_cast<std::size_t>(n), "qd_max" + joints);
          need(dt > 0.0, "dt = " + std::to_string(dt) + ": must be > 0 [s]");
          need(rest_speed(0) > 0.0 && rest_speed(1) > 0.0, "rest_speed: both entries must be > 0 [m/s, rad/s]");
          ControllerSettings s{dt, accurate, qd_max.data(), {twist_limit(0), twist_limit(1)},
                               {accel_limit(0), accel_limit(1)}, {rest_speed(0), rest_speed(1)},
                               {deadband(0), deadband(1)}};
          new (self) Controller(
              ControllerBlocks{&observer, &voting, &fsm, &translation, &rotation, &plain, &task, &stage, &supervisor},
              s);
        },
        "observer"_a, "voting"_a, "fsm"_a, "translation"_a, "rotation"_a, "plain"_a, "task"_a, "stage"_a,
        "supervisor"_a, "qd_max"_a, "dt"_a, "accurate"_a, "twist_limit"_a, "accel_limit"_a, "rest_speed"_a,
        "deadband"_a,
        // the blocks live as long as the controller that points at them
        nb::keep_alive<1, 2>(), nb::keep_alive<1, 3>(), nb::keep_alive<1, 4>(), nb::keep_alive<1, 5>(),
        nb::keep_alive<1, 6>(), nb::keep_alive<1, 7>(), nb::keep_alive<1, 8>(), nb::keep_alive<1, 9>(),
        nb::keep_alive<1, 10>());
  c.def("step",
        [](Controller& ctrl, double t, bool enabled, bool orientation, In1 q, In1 qd, In1 tau) {
          const std::size_t n = ctrl.n;
          if (q.shape(0) != n || qd.shape(0) != n || tau.shape(0) != n)
            throw nb::type_error("q, qd, tau: not n entries (the Python side checks them)");
          CountingScope scope;
          ctrl.step(t, enabled, orientation, q.data(), qd.data(), tau.data());
        },
        "t"_a.noconvert(), "enabled"_a, "orientation"_a, "q"_a.noconvert(), "qd"_a.noconvert(),
        "tau"_a.noconvert(),
        "One control cycle for a well-formed sample: t [s], q [rad], qd [rad/s], tau [N m] (float64, n).");
  m.def("_trace_steps",
        [](Controller& ctrl, In1 t, In2 q, In2 qd, In2 tau, int extra) {
          // test hook: glibc's mtrace (active when libc_malloc_debug is preloaded and MALLOC_TRACE
          // set) logs every malloc of every library (libpinocchio_default, libcoal, libstdc++,
          // ...) during the cycles (enabled, translation), then `extra` ones (the positive control)
          const std::size_t n = ctrl.n, cycles = t.shape(0);
          if (q.shape(0) != cycles || qd.shape(0) != cycles || tau.shape(0) != cycles || q.shape(1) != n ||
              qd.shape(1) != n || tau.shape(1) != n)
            throw std::invalid_argument("t (cycles,), q, qd, tau (cycles, n)");
          mtrace();
          for (std::size_t k = 0; k < cycles; ++k)
            ctrl.step(t(k), true, false, q.data() + k * n, qd.data() + k * n, tau.data() + k * n);
          for (int i = 0; i < extra; ++i) {
            double* volatile p = new double[8];
            delete[] p;
          }
          muntrace();
        },
        "controller"_a, "t"_a, "q"_a, "qd"_a, "tau"_a, "extra"_a);
  c.def("step_malformed",
        [](Controller& ctrl, double t_check, double t) {
          CountingScope scope;
          ctrl.step_malformed(t_check, t);
        },
        "t_check"_a, "t"_a,
        "One control cycle for a malformed sample (the supervisor sees t_check [s], NaN if no number).");
  c.def("reset_protective_stop",
        [](Controller& ctrl, std::optional<double> t) {
          CountingScope scope;
          return ctrl.reset_protective_stop(t.has_value(), t.value_or(0.0));
        },
        "t"_a = nb::none());
  c.def("at_rest", &Controller::at_rest);
  c.def_ro("n", &Controller::n);
  c.def_ro("accurate", &Controller::accurate);
  c.def_ro("sample_ok", &Controller::sample_ok);
  // the state between cycles (controller.py's private attributes)
  c.def_rw("brake_next", &Controller::brake_next);
  c.def_rw("rows_failing", &Controller::rows_failing);
  c.def_rw("released_since_stop", &Controller::released_since_stop);
  c.def_rw("observer_armed", &Controller::observer_armed);
  c.def_rw("was_enabled", &Controller::was_enabled);
  c.def_rw("was_orientation", &Controller::was_orientation);
  c.def_rw("cycle", &Controller::cycle);
  c.def_rw("motion", &Controller::motion);
  c.def_rw("last_motion_status", &Controller::last_motion_status);
  c.def_rw("good_t", &Controller::good_t);
  c.def_rw("good_enabled", &Controller::good_enabled);
  c.def_rw("good_orientation", &Controller::good_orientation);
  // the command's scalars (Command of command.py; -1: None for majority and axis)
  scalar(c, "status", [](const Controller& x) { return x.command.status; },
         [](Controller& x, int v) { x.command.status = v; });
  scalar(c, "motion_status", [](const Controller& x) { return x.command.motion_status; },
         [](Controller& x, int v) { x.command.motion_status = v; });
  scalar(c, "safety", [](const Controller& x) { return x.command.safety; },
         [](Controller& x, int v) { x.command.safety = v; });
  scalar(c, "protective_stop", [](const Controller& x) { return x.command.protective_stop; },
         [](Controller& x, bool v) { x.command.protective_stop = v; });
  scalar(c, "state", [](const Controller& x) { return x.command.state; },
         [](Controller& x, int v) { x.command.state = v; });
  scalar(c, "majority", [](const Controller& x) { return x.command.majority; },
         [](Controller& x, int v) { x.command.majority = v; });
  scalar(c, "axis", [](const Controller& x) { return x.command.axis; },
         [](Controller& x, int v) { x.command.axis = v; });
  scalar(c, "at_rest_flag", [](const Controller& x) { return x.command.at_rest; },
         [](Controller& x, bool v) { x.command.at_rest = v; });
  scalar(c, "slack", [](const Controller& x) { return x.command.slack; },
         [](Controller& x, double v) { x.command.slack = v; });
  scalar(c, "min_distance", [](const Controller& x) { return x.command.min_distance; },
         [](Controller& x, double v) { x.command.min_distance = v; });
  scalar(c, "cycle_time", [](const Controller& x) { return x.command.cycle_time; },
         [](Controller& x, double v) { x.command.cycle_time = v; });
  c.def("view", [](nb::handle h, const std::string& name) {
    auto& x = nb::cast<Controller&>(h);
    if (name == "wrench") return Out(x.wrench, {6}, h);
    if (name == "timing") return Out(x.timing, {8}, h);
    if (name == "q") return Out(x.good_q.data(), {x.good_q.size()}, h);
    if (name == "qd") return Out(x.good_qd.data(), {x.good_qd.size()}, h);
    if (name == "tau") return Out(x.good_tau.data(), {x.good_tau.size()}, h);
    throw std::invalid_argument("no array " + name + " (wrench, timing, q, qd, tau)");
  });
}
