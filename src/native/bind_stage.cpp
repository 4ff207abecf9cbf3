// Bindings of the native motion stage (stage.hpp). Python adapter: leadthrough/motion/native_stage.py,
// which MotionStage (motion/stage.py) uses for its one native call per cycle.
#include <optional>
#include <stdexcept>
#include <string>

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>

#include "alloc_counter.hpp"
#include "stage.hpp"
#include "bind_arrays.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using namespace leadthrough;
using namespace leadthrough::arrays;

namespace {
using Six = nb::ndarray<const double, nb::shape<6>, nb::c_contig, nb::device::cpu>;

void need_size(const In1& a, std::size_t size, const char* name) {
  need(a.shape(0) == size, std::string(name) + " must have " + std::to_string(size) + " entries, got " +
                               std::to_string(a.shape(0)));
}

// a TaskTarget given as its arrays and scalars (a target that is not the stage's own buffer)
TaskTargetView task_of(const Six& gamma, const Six& error, const Six& error_dot, const Six& feedforward,
                       bool rotational, double sigma, double sigma_dot, double sigma_ref, double sigma_dot_ref) {
  return {gamma.data(), error.data(), error_dot.data(), feedforward.data(), rotational, sigma, sigma_dot,
          sigma_ref, sigma_dot_ref};
}

StageBlocks checked(ReferenceKinematics& kin, SafetyConstraints* safety, JointAccelerationBounds& bounds,
                    AxisSpeedCap& cap, MotionQP& qp, RelaxedMotionQP& relaxed, BrakingQP& braking,
                    RedundancyQP* redundancy, ReferenceIntegrator& references) {
  const int n = references.n;
  const std::string joints = " must have n = " + std::to_string(n) + " joints (the references')";
  need(kin.n == n, "kin" + joints);
  need(bounds.n == n, "bounds" + joints);
  need(cap.n == n, "cap" + joints);
  need(qp.n == n, "qp" + joints);
  need(relaxed.n == n, "relaxed" + joints);
  need(braking.n == n, "braking" + joints);
  need(redundancy == nullptr || redundancy->n == n, "redundancy" + joints);
  if (safety != nullptr) {
    const int rows = safety->max_rows;
    const std::string budget = " must hold the safety rows' max_rows = " + std::to_string(rows);
    need(safety->n == n, "safety" + joints);
    need(qp.max_obstacle_rows >= rows, "qp.max_obstacle_rows" + budget);
    need(relaxed.qp.max_rows >= kTaskRows + rows, "relaxed (max_rows - 14)" + budget);
    need(braking.qp.max_rows >= rows, "braking.max_obstacle_rows" + budget);
    need(redundancy == nullptr || redundancy->qp.max_rows >= 6 + rows, "redundancy.max_obstacle_rows" + budget);
  }
  return {&kin, safety, &bounds, &cap, &qp, &relaxed, &braking, redundancy, &references};
}
}  // namespace

void bind_stage(nb::module_& m) {
  nb::class_<MotionStage>(m, "MotionStage")
      .def("__init__",
           [](MotionStage* self, ReferenceKinematics& kin, SafetyConstraints* safety, JointAccelerationBounds& bounds,
              AxisSpeedCap& cap, MotionQP& qp, RelaxedMotionQP& relaxed, BrakingQP& braking, RedundancyQP* redundancy,
              ReferenceIntegrator& references, double task_acceleration, double task_angular_acceleration) {
             new (self) MotionStage(checked(kin, safety, bounds, cap, qp, relaxed, braking, redundancy, references),
                                    task_acceleration, task_angular_acceleration);
           },
           "kin"_a, "safety"_a.none(), "bounds"_a, "cap"_a, "qp"_a, "relaxed"_a, "braking"_a, "redundancy"_a.none(),
           "references"_a, "task_acceleration"_a, "task_angular_acceleration"_a,
           // the blocks live as long as the stage that points at them
           nb::keep_alive<1, 2>(), nb::keep_alive<1, 3>(), nb::keep_alive<1, 4>(), nb::keep_alive<1, 5>(),
           nb::keep_alive<1, 6>(), nb::keep_alive<1, 7>(), nb::keep_alive<1, 8>(), nb::keep_alive<1, 9>(),
           nb::keep_alive<1, 10>())
      .def("step", [](MotionStage& s) {
             CountingScope scope;
             s.step(s.target.view());
           }, "One cycle for the stage's own target buffer (NativeTaskTarget).")
      .def("step_with", [](MotionStage& s, Six gamma, Six error, Six error_dot, Six feedforward, bool rotational,
                           double sigma, double sigma_dot, double sigma_ref, double sigma_dot_ref) {
             const TaskTargetView task =
                 task_of(gamma, error, error_dot, feedforward, rotational, sigma, sigma_dot, sigma_ref, sigma_dot_ref);
             CountingScope scope;
             s.step(task);
           }, "gamma"_a, "error"_a, "error_dot"_a, "feedforward"_a, "rotational"_a, "sigma"_a, "sigma_dot"_a,
           "sigma_ref"_a, "sigma_dot_ref"_a, "One cycle for a target given by its arrays and scalars.")
      .def("solve", [](MotionStage& s, In1 u_lower, In1 u_upper, Six gamma, Six error, Six error_dot,
                       Six feedforward, bool rotational, double sigma, double sigma_dot, double sigma_ref,
                       double sigma_dot_ref, std::optional<In2> obstacle_A, std::optional<In1> obstacle_b,
                       std::optional<In1> room, std::optional<In1> depth) {
             const std::size_t n = s.n;
             need_size(u_lower, n, "u_lower");
             need_size(u_upper, n, "u_upper");
             need(obstacle_A.has_value() == obstacle_b.has_value(),
                  "obstacle_A and obstacle_b must both be given or both be None");
             int m_obs = 0;
             if (obstacle_A.has_value()) {
               m_obs = (int)obstacle_A->shape(0);
               need(obstacle_A->shape(1) == n || m_obs == 0, "obstacle_A must have n = " + std::to_string(n) + " columns");
               need_size(*obstacle_b, m_obs, "obstacle_b");
               const int budget = s.blocks.safety ? s.blocks.safety->max_rows : 0;
               need(m_obs <= budget, "obstacle rows: at most the safety rows' max_rows = " + std::to_string(budget));
             }
             for (auto* a : {&room, &depth})
               if (a->has_value()) need_size(**a, m_obs, "obstacle_room and obstacle_depth");
             const TaskTargetView task =
                 task_of(gamma, error, error_dot, feedforward, rotational, sigma, sigma_dot, sigma_ref, sigma_dot_ref);
             const double* A = obstacle_A ? obstacle_A->data() : nullptr;
             const double* b = obstacle_b ? obstacle_b->data() : nullptr;
             CountingScope scope;
             s.solve(u_lower.data(), u_upper.data(), task, A, b, m_obs, room ? room->data() : nullptr,
                     depth ? depth->data() : nullptr);
           }, "u_lower"_a, "u_upper"_a, "gamma"_a, "error"_a, "error_dot"_a, "feedforward"_a, "rotational"_a,
           "sigma"_a, "sigma_dot"_a, "sigma_ref"_a, "sigma_dot_ref"_a, "obstacle_A"_a.none(), "obstacle_b"_a.none(),
           "obstacle_room"_a.none(), "obstacle_depth"_a.none())
      .def_ro("n", &MotionStage::n)
      .def_prop_ro("task_acceleration", [](const MotionStage& s) { return s.result.task_acceleration; })
      .def_prop_ro("status", [](const MotionStage& s) { return s.result.status; })
      .def_prop_ro("slack", [](const MotionStage& s) { return s.result.slack; })
      .def_prop_ro("redundancy_ok", [](const MotionStage& s) { return s.result.redundancy_ok; })
      .def_prop_ro("rows_ok", [](const MotionStage& s) { return s.result.rows_ok; })
      .def_prop_ro("min_distance", [](const MotionStage& s) { return s.result.min_distance; })
      .def_prop_ro("motion_time", [](const MotionStage& s) { return s.result.motion_time; })
      .def_prop_ro("redundancy_time", [](const MotionStage& s) { return s.result.redundancy_time; })
      .def("view", [](nb::handle h, const std::string& name) {
             auto& s = nb::cast<MotionStage&>(h);
             TaskBuffer& t = s.target;
             if (name == "u") return Out(s.result.u.data(), {(std::size_t)s.n}, h);
             if (name == "timing") return Out(s.result.timing, {4}, h);
             if (name == "gamma") return Out(t.gamma, {6}, h);
             if (name == "error") return Out(t.error, {6}, h);
             if (name == "error_dot") return Out(t.error_dot, {6}, h);
             if (name == "feedforward") return Out(t.feedforward, {6}, h);
             if (name == "scalars") return Out(t.scalars, {5}, h);
             throw std::invalid_argument("no array " + name + " (u, timing, gamma, error, error_dot, feedforward, scalars)");
           });
}
