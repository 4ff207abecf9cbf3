// Bindings of the native supervisor (supervisor.hpp). Python adapter: leadthrough/controller/native.py,
// NativeSupervisor, which the controller uses on backend "native".
//
// check_measurement takes only what needs no conversion (a float time, float64 vectors of n
// entries, C order) and raises TypeError for anything else: the adapter then does the Python
// supervisor's type checking (malformed, or a conversion of well-formed integer arrays).
#include <optional>
#include <stdexcept>
#include <string>

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>

#include "alloc_counter.hpp"
#include "supervisor.hpp"
#include "bind_arrays.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using namespace leadthrough;
using namespace leadthrough::arrays;

namespace {
void need_size(const In1& a, std::size_t size, const char* name) {
  if (a.shape(0) != size)
    throw std::invalid_argument(std::string(name) + " must have " + std::to_string(size) + " entries, got " +
                                std::to_string(a.shape(0)));
}

constexpr const char* KIND_NAMES[SUP_EVENT_KINDS] = {
    "malformed", "non_finite", "out_of_range", "stale", "missed_samples", "jump", "excessive_wrench",
    "joint_near_limit", "deadline_overrun", "references_non_finite", "note", "rows_unavailable", "qp_fallback",
    "qp_recovered", "enable_released_moving", "orientation_toggled_moving", "protective_stop_reset"};
// an event kind given by Python: one of the SUP_EVENT_KINDS codes
void need_kind(int kind, const char* name) {
  if (kind < 0 || kind >= SUP_EVENT_KINDS)
    throw std::invalid_argument(std::string(name) + " = " + std::to_string(kind) + ": must be in [0, " +
                                std::to_string(SUP_EVENT_KINDS) + ")");
}
}  // namespace

void bind_supervisor(nb::module_& m) {
  nb::class_<Supervisor>(m, "Supervisor")
      .def("__init__",
           [](Supervisor* self, In1 q_center, In1 half_range, In1 q_min, In1 q_max, In1 warn_min, In1 warn_max,
              In1 qd_limit, In1 tau_limit, In1 jump_rate, double dt, double deadline, double max_force,
              double max_moment, double jump_slack, double warning, long long bad_sample_limit,
              long long overrun_limit, int event_capacity) {
             const std::size_t n = q_center.shape(0);
             need_size(half_range, 3 * n, "half_range");
             need_size(q_min, n, "q_min");
             need_size(q_max, n, "q_max");
             need_size(warn_min, n, "warn_min");
             need_size(warn_max, n, "warn_max");
             need_size(qd_limit, n, "qd_limit");
             need_size(tau_limit, n, "tau_limit");
             need_size(jump_rate, n, "jump_rate");
             if (event_capacity < 1)
               throw std::invalid_argument("event_capacity = " + std::to_string(event_capacity) + ": must be >= 1");
             SupervisorLimits l{q_center.data(), half_range.data(), q_min.data(), q_max.data(), warn_min.data(),
                                warn_max.data(), qd_limit.data(), tau_limit.data(), jump_rate.data(), dt, deadline,
                                max_force, max_moment, jump_slack, warning, bad_sample_limit, overrun_limit};
             new (self) Supervisor(static_cast<int>(n), l, event_capacity);
           },
           "q_center"_a, "half_range"_a, "q_min"_a, "q_max"_a, "warn_min"_a, "warn_max"_a, "qd_limit"_a,
           "tau_limit"_a, "jump_rate"_a, "dt"_a, "deadline"_a, "max_force"_a, "max_moment"_a, "jump_slack"_a,
           "warning"_a, "bad_sample_limit"_a, "overrun_limit"_a, "event_capacity"_a)
      .def("reset", [](Supervisor& s, In1 q, std::optional<double> t) {
             need_size(q, s.n, "q");
             CountingScope scope;
             s.reset(q.data(), t.has_value(), t.value_or(0.0));
           }, "q"_a, "t"_a = nb::none())
      .def("reset", [](Supervisor& s, nb::none, std::optional<double> t) {
             CountingScope scope;
             s.reset(nullptr, t.has_value(), t.value_or(0.0));
           }, "q"_a.none(), "t"_a = nb::none())
      .def("check_measurement", [](Supervisor& s, double t, In1 q, In1 qd, In1 tau) {
             const std::size_t n = s.n;
             if (q.shape(0) != n || qd.shape(0) != n || tau.shape(0) != n)
               throw nb::type_error("q, qd, tau: not n entries (the adapter checks them)");
             CountingScope scope;
             return s.check_measurement(t, q.data(), qd.data(), tau.data());
           }, "t"_a.noconvert(), "q"_a.noconvert(), "qd"_a.noconvert(), "tau"_a.noconvert(),
           "A well-formed sample: a float time [s], float64 q [rad], qd [rad/s], tau [N m] of n entries.")
      .def("malformed", [](Supervisor& s, double t) {
             CountingScope scope;
             return s.malformed(t);
           }, "t"_a)
      .def("check_wrench", [](Supervisor& s, double t, In1 wrench) {
             need_size(wrench, 6, "wrench");
             CountingScope scope;
             return s.check_wrench(t, wrench.data());
           }, "t"_a, "wrench"_a)
      .def("check_cycle", [](Supervisor& s, double t, double cycle_time) {
             CountingScope scope;
             return s.check_cycle(t, cycle_time);
           }, "t"_a, "cycle_time"_a)
      .def("stop", [](Supervisor& s, double t, int cause, int note) {
             need_kind(cause, "cause");
             CountingScope scope;
             return s.stop(t, cause, note);
           }, "t"_a, "cause"_a, "note"_a = -1)
      .def("note", [](Supervisor& s, double t, int kind, int note) {
             need_kind(kind, "kind");
             CountingScope scope;
             return s.note(t, kind, note);
           }, "t"_a, "kind"_a, "note"_a)
      .def_prop_ro("pending", &Supervisor::pending)
      .def_prop_ro("capacity", &Supervisor::capacity)
      .def_prop_ro("dropped", &Supervisor::dropped)
      .def("pop_events", [](Supervisor& s) {
             // (events as tuples, dropped count, time of the first dropped event [s]); clears the queue
             nb::list out;
             for (int i = 0; i < s.pending(); ++i) {
               const SupervisorEvent& e = s.event(i);
               out.append(nb::make_tuple(e.kind, e.outcome, e.t, e.joint, e.signals, e.note, e.consecutive,
                                         e.missed, e.step, e.force, e.moment, e.cycle_time, e.q, e.last_t,
                                         e.motion_status, e.slack));
             }
             nb::tuple result = nb::make_tuple(out, s.dropped(), s.dropped_t());
             s.clear_events();
             return result;
           })
      .def_ro("n", &Supervisor::n)
      .def_ro("stopped", &Supervisor::stopped)
      .def_ro("stop_cause", &Supervisor::stop_cause)
      .def_ro("bad_samples", &Supervisor::bad_samples)
      .def_ro("overruns", &Supervisor::overruns)
      .def_ro("sample_ok", &Supervisor::sample_ok)
      .def_ro("has_last", &Supervisor::has_last)
      .def_ro("missed", &Supervisor::missed)
      .def_prop_ro("last_t", [](const Supervisor& s) -> std::optional<double> {
             return s.has_last_t ? std::optional<double>(s.last_t) : std::nullopt; })
      .def_prop_ro("good_t", [](const Supervisor& s) -> std::optional<double> {
             return s.has_good_t ? std::optional<double>(s.good_t) : std::nullopt; })
      .def("view_last_q", [](nb::handle h) {
             auto& s = nb::cast<Supervisor&>(h);
             return Out1(s.last_q.data(), {s.last_q.size()}, h);
           })
      .def("view_near", [](nb::handle h) {
             auto& s = nb::cast<Supervisor&>(h);
             return nb::ndarray<nb::numpy, bool, nb::ndim<1>>(reinterpret_cast<bool*>(s.near.data()),
                                                              {s.near.size()}, h);
           });
  nb::list names;
  for (const char* name : KIND_NAMES) names.append(name);
  m.attr("SUPERVISOR_EVENT_KINDS") = nb::tuple(names);
  m.attr("SUPERVISOR_SIGNAL_BITS") = nb::make_tuple(nb::make_tuple("q", (int)SUP_SIGNAL_Q),
                                                    nb::make_tuple("qd", (int)SUP_SIGNAL_QD),
                                                    nb::make_tuple("tau", (int)SUP_SIGNAL_TAU));
}
