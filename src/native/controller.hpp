// The whole controller cycle of Fig. 2 in one native call (issue 15): the twin of
// leadthrough/controller/controller.py, LeadThroughController.step (that module's docstring is
// the specification), mirrored method by method with the same names in the same order:
//
//   step: check_measurement -> MomentumObserver (eq. 7) -> enabled -> VotingSystem (Sec. 3.2)
//     -> _note_changes -> AxisStateMachine (Fig. 3) -> _axis_reference: admittance (eqs. 10-13)
//     and AxisTask (26b) [plain mode: _plain_reference, _deadbanded] -> _pull_scale (27)
//     -> MotionStage (26)-(29) -> references_non_finite -> _anti_windup (30), (31) -> Command
//
// Controller holds non-owning pointers to the blocks the Python adapters own (observer,
// voting, state machine, admittances, task, the one-call motion stage and its blocks, the
// supervisor), so everything done to them through the adapters (reset, resync, warm starts,
// the rest posture) acts on this cycle too, and the state the cycle keeps between calls
// (brake_next, released_since_stop, observer_armed, motion, last_motion_status, rows_failing,
// cycle, the last good sample) is public here: the Python controller reads and writes it
// through properties (controller.py), so its own step (the reference, and the path with a
// BlockTracer) and this one can take turns on the same controller.
//
// The command's arrays (q_ref, qd_ref, u: the references; the TCP pose: the kinematics) are the
// blocks' buffers; wrench and timing are this object's (the Python Command views them); the
// scalar fields are written into CommandScalars. Events: state changes go into the state
// machine's queue, the controller's notes into the supervisor's queue with numeric info
// (supervisor.hpp). No allocation after construction.
#pragma once
#include <chrono>
#include <vector>

#include "admittance.hpp"
#include "guidance.hpp"
#include "observer.hpp"
#include "stage.hpp"
#include "supervisor.hpp"
#include "task.hpp"

namespace leadthrough {

// controller.py: PULL_RAMP (the rest-posture pull is full from this many times the rest speeds)
constexpr double kPullRamp = 10.0;

// command.py, Status (higher is worse)
enum CommandStatus : int { STATUS_OK = 0, STATUS_RELAXED = 1, STATUS_HOLDING = 2, STATUS_BRAKING = 3,
                           STATUS_PROTECTIVE_STOP = 4 };

// controller.py, _motion: which axis filter is moving (None, "translation", "rotation")
enum AxisMotion : int { MOTION_NONE = 0, MOTION_TRANSLATION = 1, MOTION_ROTATION = 2 };

// the blocks of one controller, owned by the Python adapters
struct ControllerBlocks {
  MomentumObserver* observer;
  VotingSystem* voting;
  AxisStateMachine* fsm;
  TranslationAdmittance* translation;
  RotationAdmittance* rotation;
  PlainAdmittance6D* plain;
  AxisTask* task;
  MotionStage* stage;
  Supervisor* supervisor;
};

struct ControllerSettings {
  double dt;                // control period [s]
  bool accurate;            // accurate mode (voting, state machine, one axis); false: plain 6-D
  const double* qd_max;     // n: the stage's joint speed limits [rad/s] (resync clips qd)
  double twist_limit[2];    // [m/s, rad/s] v_max, w_max times (1 - SPEED_MARGIN)
  double accel_limit[2];    // [m/s^2, rad/s^2] task_acceleration, task_angular_acceleration
  double rest_speed[2];     // [m/s, rad/s] rest_speed, rest_angular_speed
  double deadband[2];       // [N, N m] force_deadband, moment_deadband
};

// Measurement of command.py: t [s], q [rad], qd [rad/s], tau [N m], the flags
struct Sample {
  double t;
  bool enabled, orientation;
  const double *q, *qd, *tau;
};

// the scalar fields of Command (command.py); -1: None (majority, axis)
struct CommandScalars {
  int status = STATUS_OK;
  int motion_status = MOTION_OPTIMAL;
  int safety = SUP_CONTINUE;
  bool protective_stop = false;
  int state = DISABLED;
  int majority = NO_AXIS;
  int axis = NO_AXIS;
  bool at_rest = true;
  double slack = 0.0;         // [m/s^2]
  double min_distance;        // [m] (inf: none computed)
  double cycle_time = 0.0;    // [s]
};

class Controller {
 public:
  Controller(const ControllerBlocks& blocks, const ControllerSettings& settings);

  // LeadThroughController.step for a well-formed sample (a float time, float64 q, qd, tau of n
  // entries): the supervisor's check_measurement decides whether it is used
  void step(double t, bool enabled, bool orientation, const double* q, const double* qd, const double* tau);
  // a sample the adapter found malformed (NativeSupervisor's type check): t_check is what the
  // supervisor sees (NaN if no number), t the sample's time as a float (NaN: not finite)
  void step_malformed(double t_check, double t);
  // LeadThroughController.reset_protective_stop: refused (false) while the robot moves
  bool reset_protective_stop(bool has_t, double t);
  bool at_rest() const;  // _at_rest

  const ControllerBlocks blocks;
  const int n;
  const double dt;
  const bool accurate;

  // the state controller.py keeps between cycles
  bool brake_next = false, rows_failing = false, released_since_stop = false, observer_armed = false;
  bool was_enabled = true, was_orientation = false;
  long long cycle = 0;
  int motion = MOTION_NONE;             // AxisMotion
  int last_motion_status = MOTION_OPTIMAL;
  // the last good sample (Measurement): its arrays are the Python _last_good's
  double good_t = 0.0;
  bool good_enabled = true, good_orientation = false;
  std::vector<double> good_q, good_qd, good_tau;

  // the command's own outputs: wrench [N, N m], timing [s] of BLOCKS (command.py)
  double wrench[6] = {};
  double timing[8] = {};
  CommandScalars command;
  bool sample_ok = true;  // the supervisor's verdict on this cycle's sample (the tracer's field)

 private:
  using Clock = std::chrono::steady_clock;
  void run(Clock::time_point start, int outcome, const Sample& arrived, double t);
  bool enabled(const Sample& m, int outcome);
  void note_changes(const Sample& m, bool at_rest);
  double pull_scale() const;
  void axis_reference(int state, const double* mu);
  void plain_reference(bool enabled, const double* mu);
  void deadbanded(const double* mu, double* wrench) const;
  void anti_windup();
  void resync(const double* q, const double* qd);
  void stage_resync(const double* q, const double* qd);  // MotionStage.resync
  void reset_warm_start();                                // MotionStage.reset_warm_start
  void fill(double sigma, double sigma_dot, double sigma_ref, double sigma_dot_ref);  // AxisTask.fill
  Sample last_good() const;
  void copy_good(const Sample& m);

  std::vector<double> qd_max_, zeros_;
  double twist_limit_[2], accel_limit_[2], rest_speed_[2], deadband_[2];
  double no_push_[6] = {};
  double accel_[6] = {};
  double plain_wrench_[6] = {};
};

}  // namespace leadthrough
