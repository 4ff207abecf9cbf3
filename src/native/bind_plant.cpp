// Binding of PlantPeriod (plant_period.hpp): the simulated robot's servo and MuJoCo steps of a
// control period. Python (leadthrough/sim/native_period.py) hands over the addresses of the
// numpy buffers, of mjModel / mjData and of the library functions, and keeps their owners alive.
#include <cstdint>
#include <stdexcept>
#include <string>
#include <tuple>
#include <vector>

#include <nanobind/nanobind.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include <mujoco/mujoco.h>

#include "plant_period.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using namespace leadthrough;

namespace {
template <class T> T* at(std::uintptr_t address) { return reinterpret_cast<T*>(address); }

const char* kBuffers[] = {"table", "lags", "q_ref", "qd_ref", "qdd_ref", "qd_lo", "qd_hi", "tau_lo", "tau_hi",
                          "qpos", "qvel", "ctrl", "applied", "tau_cmd", "tau_ext_true", "wrench", "joint_torque",
                          "q_meas", "qd_meas", "tau_meas", "obstacle_geom", "qacc", "state_bound"};
constexpr std::size_t kCount = sizeof(kBuffers) / sizeof(kBuffers[0]);

// A MuJoCo error inside the period raises what mujoco.mj_step raises for it: the Python
// exception of a callback that failed (MuJoCo reports that as its error), else mujoco.FatalError.
template <class Call>
auto as_mujoco_errors(Call&& call) -> decltype(call()) {
  try {
    return call();
  } catch (const MujocoError& e) {
    if (PyErr_Occurred()) throw nb::python_error();
    nb::object fatal = nb::module_::import_("mujoco").attr("FatalError");
    PyErr_SetString(fatal.ptr(), e.what());
    throw nb::python_error();
  }
}
}  // namespace

void bind_plant(nb::module_& m) {
  // the MuJoCo the struct layouts were compiled for (Python compares mujoco.mj_version())
  m.attr("MUJOCO_HEADER_VERSION") = mjVERSION_HEADER;
  nb::class_<PlantPeriod>(m, "PlantPeriod")
      .def("__init__",
           [](PlantPeriod* self, std::uintptr_t model, std::uintptr_t data, int n, int steps, int tcp_body,
              bool noisy, bool has_obstacles, const std::vector<std::uintptr_t>& buffers,
              std::tuple<double, double, double, double> gains, const std::vector<std::uintptr_t>& functions) {
             if (buffers.size() != kCount)
               throw std::invalid_argument("PlantPeriod buffers: " + std::to_string(buffers.size()) +
                                           " addresses, must be " + std::to_string(kCount));
             for (std::size_t i = 0; i < kCount; ++i)
               if (buffers[i] == 0) throw std::invalid_argument(std::string("PlantPeriod buffer ") + kBuffers[i] +
                                                                " = 0: must be an array's address");
             if (functions.size() != 10)
               throw std::invalid_argument("PlantPeriod functions: " + std::to_string(functions.size()) +
                                           " addresses, must be 10 (mj_step, mj_applyFT, dgemv, dgesv, "
                                           "mj_kinematics, mj_comPos, mj_comVel, mj_objectVelocity, "
                                           "_mjPRIVATE_setTlsLogHandler, _mjPRIVATE_getGlobalLogHandler)");
             for (auto f : functions)
               if (!f) throw std::invalid_argument("PlantPeriod: a function address is 0");
             if (!model || !data) throw std::invalid_argument("PlantPeriod: model and data must be addresses, not 0");
             if (n < 1 || steps < 1) throw std::invalid_argument("PlantPeriod: n and steps must be >= 1");
             const auto& a = buffers;
             PlantBuffers b{at<const double>(a[0]),  at<const double>(a[1]),  at<const double>(a[2]),
                            at<const double>(a[3]),  at<const double>(a[4]),  at<const double>(a[5]),
                            at<const double>(a[6]),  at<const double>(a[7]),  at<const double>(a[8]),
                            std::get<0>(gains),      std::get<1>(gains),      std::get<2>(gains),
                            std::get<3>(gains),
                            at<double>(a[9]),        at<double>(a[10]),       at<double>(a[11]),
                            at<double>(a[12]),       at<double>(a[13]),       at<double>(a[14]),
                            at<double>(a[15]),       at<const double>(a[16]), at<double>(a[17]),
                            at<double>(a[18]),       at<double>(a[19]),       at<const uint8_t>(a[20]),
                            at<const double>(a[21]), at<const double>(a[22])};
             const Functions f{reinterpret_cast<MjStepFn>(functions[0]), reinterpret_cast<MjApplyFTFn>(functions[1]),
                               reinterpret_cast<DgemvFn>(functions[2]), reinterpret_cast<DgesvFn>(functions[3]),
                               reinterpret_cast<MjFn>(functions[4]), reinterpret_cast<MjFn>(functions[5]),
                               reinterpret_cast<MjFn>(functions[6]), reinterpret_cast<MjObjectVelocityFn>(functions[7]),
                               reinterpret_cast<SetLogHandlerFn>(functions[8]),
                               reinterpret_cast<GetLogHandlerFn>(functions[9])};
             new (self) PlantPeriod(at<const mjModel>(model), at<mjData>(data), n, steps, tcp_body, noisy,
                                    has_obstacles, b, f);
           },
           "model"_a, "data"_a, "n"_a, "steps"_a, "tcp_body"_a, "noisy"_a, "has_obstacles"_a, "buffers"_a,
           "gains"_a, "functions"_a)
      .def("run",
           [](PlantPeriod& self, std::uintptr_t wrenches, std::uintptr_t reset, std::uintptr_t B,
              std::uintptr_t tau_ff, std::uintptr_t integral, double t_ref, int prepared, std::uintptr_t noise,
              bool disturbed) {
             const PeriodResult r = as_mujoco_errors([&] {
               return self.run(at<const double>(wrenches), at<const uint8_t>(reset), at<const double>(B),
                               at<const double>(tau_ff), at<double>(integral), t_ref, prepared,
                               at<const double>(noise), disturbed);
             });
             return std::make_tuple(r.contact_steps, r.last_contacts, r.next, r.pushing, r.state_ok);
           },
           "wrenches"_a, "reset"_a, "B"_a, "tau_ff"_a, "integral"_a, "t_ref"_a, "prepared"_a, "noise"_a, "disturbed"_a)
      .def(
          "tcp_state",
          [](PlantPeriod& self, double synced_time, std::uintptr_t position, std::uintptr_t rotation,
             std::uintptr_t twist) {
            return as_mujoco_errors(
                [&] { return self.tcp_state(synced_time, at<double>(position), at<double>(rotation), at<double>(twist)); });
          },
          "synced_time"_a, "position"_a, "rotation"_a, "twist"_a);
}
