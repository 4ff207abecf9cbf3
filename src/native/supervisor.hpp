// The safety supervisor in C++ (issue 15): leadthrough/controller/supervisor.py, Supervisor, is
// the specification, mirrored one to one (the same names, the same checks in the same order, the
// same arithmetic): check_measurement (stale, non_finite, out_of_range, jump, missed_samples,
// joint_near_limit once per entry), check_wrench (excessive_wrench), check_cycle
// (deadline_overrun, overrun_limit), stop and its latch, bad_sample_limit, reset and note.
// "malformed" (a time that is no number, arrays of the wrong type or shape) is Python type
// checking: the binding boundary decides it (controller/native.py) and calls malformed().
//
// Events are plain structs in a queue of fixed capacity, allocated by the constructor: the checks
// allocate nothing. The Python adapter (controller/native.py, NativeSupervisor) turns them into
// leadthrough.events.Event objects with the Python supervisor's info dicts. A full queue keeps
// its oldest events and counts the ones it cannot hold (dropped(), dropped_t()); the adapter
// reports that count as an "events_dropped" event, so none is lost silently.
#pragma once
#include <vector>

namespace leadthrough {

// controller/supervisor.py, Outcome (higher wins)
enum SupervisorOutcome : int { SUP_CONTINUE = 0, SUP_HOLD = 1, SUP_BRAKE = 2, SUP_PROTECTIVE_STOP = 3 };

// the events the supervisor raises itself (leadthrough.events.EventKind, by name in the binding);
// SUP_NOTE: an event whose kind and info the adapter keeps (SupervisorEvent::note is its index)
enum SupervisorEventKind : int {
  SUP_MALFORMED = 0,
  SUP_NON_FINITE,
  SUP_OUT_OF_RANGE,
  SUP_STALE,
  SUP_MISSED_SAMPLES,
  SUP_JUMP,
  SUP_EXCESSIVE_WRENCH,
  SUP_JOINT_NEAR_LIMIT,
  SUP_DEADLINE_OVERRUN,
  SUP_REFERENCES_NON_FINITE,
  SUP_NOTE,
  // the controller's own notes (controller.cpp): their info is numeric (SupervisorEvent's
  // motion_status, slack), so the adapter needs no per-note Python object
  SUP_ROWS_UNAVAILABLE,
  SUP_QP_FALLBACK,
  SUP_QP_RECOVERED,
  SUP_ENABLE_RELEASED_MOVING,
  SUP_ORIENTATION_TOGGLED_MOVING,
  SUP_PROTECTIVE_STOP_RESET,
  SUP_EVENT_KINDS
};

// the "outcome" key of an event's info
enum SupervisorEventOutcome : int { SUP_EVENT_NO_OUTCOME = 0, SUP_EVENT_HOLD = 1, SUP_EVENT_PROTECTIVE_STOP = 2 };

// non_finite: which signals hold a NaN or an infinity (bits)
enum SupervisorSignal : int { SUP_SIGNAL_Q = 1, SUP_SIGNAL_QD = 2, SUP_SIGNAL_TAU = 4 };

// One event; which fields mean something depends on kind and outcome (supervisor.py, _event calls):
//   hold (first bad sample): stale: last_t [s]; non_finite: signals; jump: joint, step [rad]
//   protective stop after bad_sample_limit held samples: consecutive
//   out_of_range: joint (the first bad one); excessive_wrench: force [N], moment [N m]
//   missed_samples: missed; joint_near_limit: joint, q [rad]
//   deadline_overrun: cycle_time [s], consecutive (the deadline is the supervisor's)
//   qp_fallback, qp_recovered: motion_status (MotionStatus of stage.hpp), slack [m/s^2]
struct SupervisorEvent {
  double t = 0.0;         // [s]
  int kind = SUP_NOTE;    // SupervisorEventKind
  int outcome = SUP_EVENT_NO_OUTCOME;
  int joint = -1;         // joint index, -1: none
  int signals = 0;        // SupervisorSignal bits
  int note = -1;          // the adapter's index of a note's kind and info, -1: none
  long long consecutive = 0;
  long long missed = 0;
  double step = 0.0;        // [rad]
  double force = 0.0;       // [N]
  double moment = 0.0;      // [N m]
  double cycle_time = 0.0;  // [s]
  double q = 0.0;           // [rad]
  double last_t = 0.0;      // [s]
  int motion_status = 0;    // MotionStatus (stage.hpp)
  double slack = 0.0;       // [m/s^2 or rad/s^2]
};

struct SupervisorLimits {
  // the Python supervisor's derived arrays, passed as it computed them (the same numbers):
  const double* q_center;    // n: centre of the tolerated position range [rad] (0: continuous)
  const double* half_range;  // 3n: half ranges of q [rad] (inf: continuous), qd [rad/s], tau [N m]
  const double* q_min;       // n: lower position limit minus the tolerance [rad]
  const double* q_max;       // n: upper position limit plus the tolerance [rad]
  const double* warn_min;    // n: lower position limit plus limit_warning [rad]
  const double* warn_max;    // n: upper position limit minus limit_warning [rad]
  const double* qd_limit;    // n: 1.5 qd_max [rad/s]
  const double* tau_limit;   // n: 1.5 tau_max [N m]
  const double* jump_rate;   // n: 1.5 qd_max [rad/s]
  double dt;                 // control period [s]
  double deadline;           // compute budget of one cycle [s]
  double max_force;          // [N]
  double max_moment;         // [N m]
  double jump_slack;         // [rad]
  double warning;            // limit_warning + position_tolerance [rad]
  long long bad_sample_limit;  // [cycles]
  long long overrun_limit;     // [cycles]
};

class Supervisor {
 public:
  Supervisor(int n, const SupervisorLimits& limits, int event_capacity);

  // supervisor.py, Supervisor.reset: q (n entries) or nullptr for None; has_t false for None
  void reset(const double* q, bool has_t, double t);
  // the checks; each returns a SupervisorOutcome
  int check_measurement(double t, const double* q, const double* qd, const double* tau);
  int malformed(double t);  // a sample the adapter found malformed (t NaN if it is no number)
  int check_wrench(double t, const double* wrench);
  int check_cycle(double t, double cycle_time);
  // a protective stop of the given cause (SupervisorEventKind; note >= 0: the adapter's info)
  int stop(double t, int cause, int note = -1);
  // an event raised by the controller itself; false if the queue was full (counted as dropped)
  bool note(double t, int kind, int note_index);
  // a note of the controller with numeric info (qp_fallback, qp_recovered: motion_status, slack)
  void note_motion(double t, int kind, int motion_status, double slack);

  // the event queue
  int pending() const { return count_; }
  int capacity() const { return static_cast<int>(events_.size()); }
  const SupervisorEvent& event(int i) const { return events_[i]; }
  long long dropped() const { return dropped_; }
  double dropped_t() const { return dropped_t_; }  // time of the first dropped event [s]
  void clear_events() { count_ = 0; dropped_ = 0; dropped_t_ = 0.0; }

  int n;
  // the latches and counters of supervisor.py (None: has_* false)
  bool stopped = false;
  int stop_cause = -1;  // SupervisorEventKind of the stop, -1: None
  long long bad_samples = 0;
  long long overruns = 0;
  bool missed = false;  // _missed: samples were missed and no good sample has come since
  bool sample_ok = true;
  bool has_last = false;
  bool has_last_t = false;
  double last_t = 0.0;
  bool has_good_t = false;
  double good_t = 0.0;
  std::vector<double> last_q;
  std::vector<unsigned char> near;  // numpy bool (one byte each)

 private:
  int bad(double t, SupervisorEvent e);
  int stop_with(double t, SupervisorEvent e);
  void arrived(double t);
  void push(double t, SupervisorEvent e);
  void limits(double t, const double* q);
  int first_bad(const double* q, const double* qd, const double* tau) const;
  double since_good(double t) const;

  std::vector<double> center_, half_, q_min_, q_max_, warn_min_, warn_max_, qd_limit_, tau_limit_, jump_rate_;
  std::vector<double> buf_, step_, allowed_;
  double dt_, deadline_, max_force_, max_moment_, slack_, warning_;
  long long bad_sample_limit_, overrun_limit_;
  std::vector<SupervisorEvent> events_;
  int count_ = 0;
  long long dropped_ = 0;
  double dropped_t_ = 0.0;
};

}  // namespace leadthrough
