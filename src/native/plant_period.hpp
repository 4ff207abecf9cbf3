// One control period of the simulated robot's plant: the joint servo and the MuJoCo steps of
// SimRobot.write, compiled. The Python code (sim/servo.py JointServo.torque, sim/plant.py
// Plant.step, Plant.set_wrench) is the specification; this computes the same bits: the same
// operations in the same order, SSE2 without FMA, numpy's clip and minimum/maximum rules, the
// servo's B a through the very BLAS function numpy's dot calls (its address comes from Python),
// and MuJoCo's own mj_step and mj_applyFT (addresses of the loaded library's functions).
#pragma once

#include <cstdint>
#include <stdexcept>
#include <vector>

#include <mujoco/mjdata.h>
#include <mujoco/mjmodel.h>
#include <mujoco/mjtype.h>

namespace leadthrough {

using MjStepFn = void (*)(const mjModel*, mjData*);
using MjApplyFTFn = void (*)(const mjModel*, mjData*, const mjtNum*, const mjtNum*, const mjtNum*, int, mjtNum*);
// cblas_dgemv of an ILP64 OpenBLAS (order, trans, m, n, alpha, A, lda, x, incx, beta, y, incy)
using DgemvFn = void (*)(int, int, int64_t, int64_t, double, const double*, int64_t, const double*, int64_t,
                         double, double*, int64_t);

// The Python objects' buffers, read and written in place (addresses of numpy arrays that live
// as long as the plant).
struct PlantBuffers {
  // JointServo
  const double* table;    // (2 steps, n): the positions, then the velocities of the period's steps
  const double* lags;     // (steps,) [s] the lags the table was computed for
  const double* q_ref;    // [rad], qd_ref [rad/s], qdd_ref [rad/s^2]: the quadratic hold
  const double* qd_ref;
  const double* qdd_ref;
  const double* qd_lo;    // [rad/s] velocity command limits
  const double* qd_hi;
  const double* tau_lo;   // [N m] effort limits
  const double* tau_hi;
  double kp, kv, ki_dt;   // [1/s], [1/s], [1/s] (k_i dt)
  double back;            // [1] k_i / k_v dt, the back-calculation's gain
  // Plant
  double* qpos;           // the joints' views of mjData (contiguous, n)
  double* qvel;
  double* ctrl;
  double* applied;        // the joints' view of qfrc_applied
  double* tau_cmd;        // [N m] the commanded torque as measured (noise-free)
  double* tau_ext_true;   // [N m] the sample's true external torque
  double* wrench;         // (6,) the plant's push (force, torque) [N, N m]
  const double* joint_torque;  // [N m] the joints' disturbance
  double* q_meas;         // the noisy plant's measured signals (unused noise-free)
  double* qd_meas;
  double* tau_meas;
  const uint8_t* obstacle_geom;  // (ngeom,) 1 for an obstacle's geom
  const double* qacc;     // the joints' view of qacc
  const double* state_bound;  // (3 n,) bounds of |q|, |qd|, |qdd| (SimRobot._check_stability)
};

// LAPACK dgesv of an ILP64 OpenBLAS (n, nrhs, A, lda, ipiv, b, ldb, info), Fortran arguments
using DgesvFn = void (*)(const int64_t*, const int64_t*, double*, const int64_t*, int64_t*, double*, const int64_t*,
                         int64_t*);
using MjFn = void (*)(const mjModel*, mjData*);  // mj_kinematics, mj_comPos, mj_comVel
using MjObjectVelocityFn = void (*)(const mjModel*, const mjData*, int, int, mjtNum*, int);
// MuJoCo's thread-local log handler (set, returns the previous one) and its global one: the
// functions mujoco's Python bindings wrap every call into MuJoCo with (python/mujoco/errors.h)
using SetLogHandlerFn = mjfLogHandler (*)(mjfLogHandler);
using GetLogHandlerFn = mjfLogHandler (*)();

struct Functions {  // of the loaded libraries
  MjStepFn step;
  MjApplyFTFn apply_ft;
  DgemvFn dgemv;
  DgesvFn dgesv;
  MjFn kinematics, com_pos, com_vel;
  MjObjectVelocityFn object_velocity;
  SetLogHandlerFn set_tls_log_handler;
  GetLogHandlerFn global_log_handler;
};

// An error MuJoCo raised inside a period (mju_error: its default handler would print it and end
// the process). The message is "function: subject", as mujoco.FatalError's in Python.
struct MujocoError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct PeriodResult {
  int contact_steps = 0;   // steps that ended with a robot-obstacle contact
  int last_contacts = 0;   // the contacts after the last step
  int next = 0;            // the servo's next table row
  bool pushing = false;    // the last wrench is not zero
  bool state_ok = false;   // every |q|, |qd|, |qdd| within state_bound after the last step
};

class PlantPeriod {
 public:
  PlantPeriod(const mjModel* m, mjData* d, int n, int steps, int tcp_body, bool noisy, bool has_obstacles,
              const PlantBuffers& buffers, const Functions& functions);

  // The period's `steps` plant steps. wrenches (steps, 6) [N, N m]: the push at each step;
  // reset (steps,): whether the push was set anew before that step (Plant.set_wrench);
  // B (n, n) C order and tau_ff (n,): the servo's nominal inertia and feed-forward;
  // integral (n,): the servo's integral [rad/s^2], advanced in place; t_ref [s]: the reference's
  // time; prepared: the servo's table rows that hold (JointServo._lags); noise (steps, 3, n): the
  // noise of the steps (noisy plant); disturbed: joint_torque is not zero.
  // A MuJoCo error inside the period throws MujocoError (the state is then not to be trusted).
  PeriodResult run(const double* wrenches, const uint8_t* reset, const double* B, const double* tau_ff,
                   double* integral, double t_ref, int prepared, const double* noise, bool disturbed);

  // Plant.tcp_pose_into and tcp_twist_into: the bodies' kinematics of the current state unless
  // synced_time [s] is the current time (Plant._sync_kinematics), then the TCP's position [m],
  // rotation matrix (row-major) and twist (linear [m/s], angular [rad/s]); returns the time synced.
  double tcp_state(double synced_time, double* position, double* rotation, double* twist);

 private:
  PeriodResult steps(const double* wrenches, const uint8_t* reset, const double* B, const double* tau_ff,
                     double* integral, double t_ref, int prepared, const double* noise, bool disturbed);
  double sync_tcp(double synced_time, double* position, double* rotation, double* twist);
  void torque(double t, double t_ref, const double* B, const double* tau_ff, double* integral);

  const mjModel* m_;
  mjData* d_;
  int n_, steps_, tcp_body_;
  bool noisy_, has_obstacles_;
  PlantBuffers b_;
  Functions f_;
  int next_ = 0, prepared_ = 0;
  std::vector<double> pos_, vel_, error_, acc_, following_, clipped_, lu_, delivered_;
  std::vector<int64_t> pivots_;
};

}  // namespace leadthrough
