// The controller cycle in one call (controller.hpp); every method names the controller.py
// method it mirrors, in that module's order.
#include "controller.hpp"
#include "python_rules.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace leadthrough {

namespace {
// x ** 2 of a numpy float64 scalar (controller.py's _at_rest and _pull_scale): libm's pow, as
// numpy's scalar power (supervisor.cpp, numpy_square)
double numpy_square(double x) {
  static volatile double two = 2.0;
  return std::pow(x, two);
}
double norm3(const double* x) { return std::sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]); }
double seconds(std::chrono::steady_clock::duration d) { return std::chrono::duration<double>(d).count(); }

// command.py, overall_status
int overall_status(int motion, int safety, bool protective_stop) {
  if (protective_stop) return STATUS_PROTECTIVE_STOP;
  static constexpr int of_motion[3] = {STATUS_OK, STATUS_RELAXED, STATUS_BRAKING};
  static constexpr int of_outcome[4] = {STATUS_OK, STATUS_HOLDING, STATUS_BRAKING, STATUS_PROTECTIVE_STOP};
  return std::max(of_motion[motion], of_outcome[safety]);
}
}  // namespace

Controller::Controller(const ControllerBlocks& b, const ControllerSettings& s)
    : blocks(b), n(b.stage->n), dt(s.dt), accurate(s.accurate), good_q(n, 0.0), good_qd(n, 0.0),
      good_tau(n, 0.0), qd_max_(s.qd_max, s.qd_max + n), zeros_(n, 0.0) {
  for (int i = 0; i < 2; ++i) {
    twist_limit_[i] = s.twist_limit[i];
    accel_limit_[i] = s.accel_limit[i];
    rest_speed_[i] = s.rest_speed[i];
    deadband_[i] = s.deadband[i];
  }
  command.min_distance = std::numeric_limits<double>::infinity();
}

Sample Controller::last_good() const {
  return {good_t, good_enabled, good_orientation, good_q.data(), good_qd.data(), good_tau.data()};
}

void Controller::copy_good(const Sample& m) {  // Measurement.copy_from
  good_t = m.t;
  std::copy(m.q, m.q + n, good_q.begin());
  std::copy(m.qd, m.qd + n, good_qd.begin());
  std::copy(m.tau, m.tau + n, good_tau.begin());
  good_enabled = m.enabled;
  good_orientation = m.orientation;
}

// -- the cycle ------------------------------------------------------------------------------
void Controller::step(double t, bool enabled_, bool orientation, const double* q, const double* qd,
                      const double* tau) {
  const Clock::time_point start = Clock::now();
  const int outcome = blocks.supervisor->check_measurement(t, q, qd, tau);
  run(start, outcome, Sample{t, enabled_, orientation, q, qd, tau}, t);
}

void Controller::step_malformed(double t_check, double t) {
  const Clock::time_point start = Clock::now();
  const int outcome = blocks.supervisor->malformed(t_check);
  // never used: a malformed sample is never sample_ok, the cycle runs on the last good one
  run(start, outcome, last_good(), t);
}

// LeadThroughController.step after check_measurement (t: the sample's time)
void Controller::run(Clock::time_point start, int outcome, const Sample& arrived, double t) {
  Supervisor& sup = *blocks.supervisor;
  MotionStage& stage = *blocks.stage;
  CommandScalars& cmd = command;
  sample_ok = sup.sample_ok;
  const double t_now = std::isfinite(t) ? t : good_t;
  const double* mu;
  if (!sample_ok) {  // unusable: the cycle runs on the last good sample, seeing no push
    mu = no_push_;
  } else {
    if (outcome == SUP_BRAKE) {  // samples were missed: the observer's integral is off,
      observer_armed = false;    // and the servo has held the robot meanwhile:
      blocks.voting->reset();    // restart the references from where it is
      resync(arrived.q, arrived.qd);
    }
    if (observer_armed) {
      blocks.observer->update(arrived.q, arrived.qd, arrived.tau, true);
      mu = blocks.observer->wrench.data();
      outcome = std::max(outcome, sup.check_wrench(arrived.t, mu));
    } else {
      // (re)start the residual from this sample: eq. (7) integrates from p_0 to the *next*
      // sample, so this cycle has no estimate yet (no push seen)
      blocks.observer->reset(arrived.q, arrived.qd);
      mu = blocks.observer->wrench.data();
      observer_armed = true;
    }
    copy_good(arrived);
  }
  const Sample m = last_good();  // the sample of this cycle (the arrived one if it was good)
  if (brake_next) {
    outcome = std::max(outcome, static_cast<int>(SUP_BRAKE));
    brake_next = false;
  }
  const bool en = enabled(m, outcome);
  const Clock::time_point t1 = Clock::now();
  timing[0] = seconds(t1 - start);
  Clock::time_point t2, t3;
  int state;
  if (accurate) {
    const int majority = blocks.voting->update(mu, m.orientation);
    t2 = Clock::now();
    const bool rest = at_rest();
    note_changes(m, rest);
    // a new axis only from an estimate that sees every direction (controller.py)
    const bool ready = rest && !(blocks.observer->status & OBSERVER_DAMPED);
    state = blocks.fsm->update(en, m.orientation, majority, ready, t_now,
                               en == m.enabled ? ENABLE_RELEASED : SUPERVISOR);
    t3 = Clock::now();
    axis_reference(state, mu);
    cmd.majority = majority;
  } else {
    t2 = t3 = t1;
    state = en ? STOP : DISABLED;
    if (state != cmd.state)
      blocks.fsm->record(t_now, cmd.state, state, en ? ENABLED : (m.enabled ? SUPERVISOR : ENABLE_RELEASED));
    plain_reference(en, mu);
    cmd.majority = NO_AXIS;
  }
  const Clock::time_point t4 = Clock::now();
  timing[1] = seconds(t2 - t1);
  timing[2] = seconds(t3 - t2);
  timing[3] = seconds(t4 - t3);

  if (stage.blocks.redundancy != nullptr) stage.blocks.redundancy->set_pull_scale(pull_scale());
  const MotionResult& result = stage.step(stage.target.view());
  if (!result.rows_ok) {  // no rows could be built: never move on without them
    outcome = std::max(outcome, static_cast<int>(SUP_BRAKE));
    if (!rows_failing) sup.note(t_now, SUP_ROWS_UNAVAILABLE, -1);
    brake_next = true;
  }
  rows_failing = !result.rows_ok;
  const ReferenceIntegrator& refs = *stage.blocks.references;
  if (!(std::isfinite(refs.q.squaredNorm()) && std::isfinite(refs.qd.squaredNorm()))) {
    // never hand a non-finite reference to the servo: hold where the robot was measured
    outcome = std::max(outcome, sup.stop(t_now, SUP_REFERENCES_NON_FINITE));
    stage_resync(good_q.data(), zeros_.data());  // 0.0 * _last_good.qd (finite: a good sample)
    anti_windup();
  }
  const Clock::time_point t5 = Clock::now();
  anti_windup();
  const Clock::time_point end = Clock::now();
  timing[4] = result.timing[0];
  timing[5] = result.timing[1];
  timing[6] = result.timing[2];
  timing[7] = result.timing[3] + seconds(end - t5);

  if (result.status != last_motion_status) {
    sup.note_motion(m.t, result.status ? SUP_QP_FALLBACK : SUP_QP_RECOVERED, result.status, result.slack);
    last_motion_status = result.status;
  }
  cmd.motion_status = result.status;
  cmd.safety = outcome;
  cmd.protective_stop = sup.stopped;
  cmd.status = overall_status(result.status, outcome, sup.stopped);
  cmd.slack = result.slack;
  if (stage.blocks.safety != nullptr) cmd.min_distance = result.min_distance;
  cmd.state = state;
  cmd.axis = accurate ? blocks.fsm->axis : NO_AXIS;
  std::copy(mu, mu + 6, wrench);
  cmd.at_rest = at_rest();
  cycle += 1;
  cmd.cycle_time = seconds(Clock::now() - start);
}

void Controller::resync(const double* q, const double* qd) {  // _resync
  stage_resync(q, qd);
  anti_windup();
}

// MotionStage.resync: the references restart from q, qd, clipped into the limits
void Controller::stage_resync(const double* q, const double* qd) {
  const StageBlocks& s = blocks.stage->blocks;
  ReferenceIntegrator& refs = *s.references;
  s.bounds->reset(q);  // a joint held inside the margin band stays where it is
  for (int i = 0; i < n; ++i) {
    refs.q[i] = std::min(std::max(q[i], s.bounds->q_lo[i]), s.bounds->q_hi[i]);    // np.clip
    refs.qd[i] = std::min(std::max(qd[i], -qd_max_[i]), qd_max_[i]);
  }
  s.kin->update(refs.q.data(), refs.qd.data());
  reset_warm_start();
}

// MotionStage.reset_warm_start
void Controller::reset_warm_start() {
  const StageBlocks& s = blocks.stage->blocks;
  s.qp->reset_warm_start();
  if (s.redundancy != nullptr) s.redundancy->reset_warm_start();
  s.cap->reset();
}

bool Controller::reset_protective_stop(bool has_t, double t) {
  Supervisor& sup = *blocks.supervisor;
  if (!sup.stopped || !at_rest()) return false;
  sup.reset(good_q.data(), has_t, t);
  observer_armed = false;
  blocks.voting->reset();
  sup.note(has_t ? t : good_t, SUP_PROTECTIVE_STOP_RESET, -1);
  released_since_stop = false;
  return true;
}

// _enabled: the enabling device as the state machine sees it (released while the supervisor
// brakes or stops; a stop is reset by releasing and pressing it again with the robot at rest)
bool Controller::enabled(const Sample& m, int outcome) {
  if (blocks.supervisor->stopped) {
    if (!m.enabled)
      released_since_stop = true;
    else if (released_since_stop && reset_protective_stop(true, m.t))
      return true;
    return false;
  }
  return m.enabled && outcome < SUP_BRAKE;
}

void Controller::note_changes(const Sample& m, bool rest) {  // _note_changes
  if (!rest) {
    if (was_enabled && !m.enabled) blocks.supervisor->note(m.t, SUP_ENABLE_RELEASED_MOVING, -1);
    if (m.orientation != was_orientation && blocks.fsm->state >= TRANSLATE_X)
      blocks.supervisor->note(m.t, SUP_ORIENTATION_TOGGLED_MOVING, -1);
  }
  was_enabled = m.enabled;
  was_orientation = m.orientation;
}

// -- references -----------------------------------------------------------------------------
bool Controller::at_rest() const {  // _at_rest: the commanded TCP slower than both rest speeds
  const auto& w = blocks.stage->blocks.kin->twist;
  return std::sqrt(numpy_square(w[0]) + numpy_square(w[1]) + numpy_square(w[2])) < rest_speed_[0] &&
         std::sqrt(numpy_square(w[3]) + numpy_square(w[4]) + numpy_square(w[5])) < rest_speed_[1];
}

// _pull_scale: the rest-posture pull's share (27), 0 at rest, 1 from kPullRamp rest speeds
double Controller::pull_scale() const {
  const auto& w = blocks.stage->blocks.kin->twist;
  const double s = py_max(std::sqrt(numpy_square(w[0]) + numpy_square(w[1]) + numpy_square(w[2])) / rest_speed_[0],
                          std::sqrt(numpy_square(w[3]) + numpy_square(w[4]) + numpy_square(w[5])) / rest_speed_[1]);
  return py_min(py_max((s - 1.0) / (kPullRamp - 1.0), 0.0), 1.0);
}

// NativeAxisTask.fill into the stage's own target (NativeTaskTarget)
void Controller::fill(double sigma, double sigma_dot, double sigma_ref, double sigma_dot_ref) {
  const ReferenceKinematics& kin = *blocks.stage->blocks.kin;
  TaskBuffer& target = blocks.stage->target;
  const AxisTask& task = *blocks.task;
  task.fill(kin.position.data(), kin.rotation.data(), kin.twist.data(),
            TaskArrays{target.gamma, target.error, target.error_dot, target.feedforward}, sigma, sigma_dot);
  double* s = target.scalars;
  if (task.active) {
    s[0] = task.rotational ? 1.0 : 0.0;
    s[1] = sigma;
    s[2] = sigma_dot;
    s[3] = sigma_ref;
    s[4] = sigma_dot_ref;
  } else {
    s[0] = s[1] = s[2] = s[3] = s[4] = 0.0;
  }
}

void Controller::axis_reference(int state, const double* mu) {  // _axis_reference
  AxisStateMachine& fsm = *blocks.fsm;
  const ReferenceKinematics& kin = *blocks.stage->blocks.kin;
  if (fsm.entered_axis) {
    reset_warm_start();  // the speed cap's history belongs to the last axis
    const bool rotational = fsm.mode == MOTION_ROTATION;
    if (rotational)
      blocks.rotation->start(kin.rotation.data(), fsm.axis);
    else
      blocks.translation->start(kin.position.data(), fsm.axis);
    blocks.task->start(kin.position.data(), kin.rotation.data(), fsm.axis, rotational);
    motion = fsm.mode;
  }
  if (motion == MOTION_NONE) {
    fill(0.0, 0.0, 0.0, 0.0);
    return;
  }
  const bool rotational = motion == MOTION_ROTATION;
  AdmittanceFilter& flt = rotational ? blocks.rotation->filter : blocks.translation->filter;
  const double sigma = flt.sigma, sigma_dot = flt.sigma_dot;
  if (state >= TRANSLATE_X) {
    double push = 0.0;  // fsm.n @ mu
    for (int i = 0; i < 6; ++i) push += fsm.n[i] * mu[i];
    if (rotational)  // publishes its reference too (anti-windup uses it)
      blocks.rotation->update(push);
    else
      blocks.translation->update(push);
  } else {  // Stop / Disabled: brake along the axis at the task acceleration limit
    const double limit = accel_limit_[rotational ? 1 : 0] * dt;
    const double speed = py_max(std::fabs(sigma_dot) - limit, 0.0);
    const double next_dot = std::copysign(speed, sigma_dot);
    const double braked = sigma + 0.5 * dt * (sigma_dot + next_dot);
    if (rotational)
      blocks.rotation->overwrite(braked, next_dot);
    else
      flt.overwrite(braked, next_dot);
    if (speed == 0.0 && at_rest()) {
      motion = MOTION_NONE;
      blocks.task->hold(kin.position.data(), kin.rotation.data());
      fill(0.0, 0.0, 0.0, 0.0);
      return;
    }
  }
  fill(sigma, sigma_dot, flt.sigma, flt.sigma_dot);
}

// _plain_reference: 6-D admittance; the target is its acceleration over the step, limited in
// speed and acceleration
void Controller::plain_reference(bool en, const double* mu) {
  const ReferenceKinematics& kin = *blocks.stage->blocks.kin;
  const double* twist = kin.twist.data();
  double* accel = accel_;
  if (en) {
    deadbanded(mu, plain_wrench_);
    blocks.plain->update(plain_wrench_);
    const double* twist_ref = blocks.plain->twist_ref.data();
    for (int i = 0; i < 6; ++i) accel[i] = (twist_ref[i] - twist[i]) / dt;
    // never ask for more than the speed limits allow at the end of the step
    for (int part = 0; part < 2; ++part) {
      const int o = 3 * part;
      double target[3];
      for (int i = 0; i < 3; ++i) target[i] = twist[o + i] + dt * accel[o + i];
      const double speed = norm3(target), limit = twist_limit_[part];
      if (speed > limit)
        for (int i = 0; i < 3; ++i) accel[o + i] = (target[i] * (limit / speed) - twist[o + i]) / dt;
    }
  } else {  // brake
    for (int i = 0; i < 6; ++i) accel[i] = twist[i] / -dt;
  }
  for (int part = 0; part < 2; ++part) {
    const int o = 3 * part;
    const double size = norm3(accel + o), limit = accel_limit_[part];
    if (size > limit)
      for (int i = 0; i < 3; ++i) accel[o + i] *= limit / size;
  }
  TaskBuffer& target = blocks.stage->target;
  for (int i = 0; i < 6; ++i) {
    target.gamma[i] = 0.0;
    target.error[i] = 0.0;
    target.error_dot[i] = 0.0;
    target.feedforward[i] = accel[i];
  }
  for (int i = 1; i < 5; ++i) target.scalars[i] = 0.0;  // sigma .. sigma_dot_ref (rotational kept)
}

void Controller::deadbanded(const double* mu, double* w) const {  // _deadbanded
  bool finite = true;
  for (int i = 0; i < 6; ++i) {
    w[i] = mu[i];
    finite = finite && std::isfinite(mu[i]);
  }
  if (!finite)
    for (int i = 0; i < 6; ++i) w[i] = 0.0;
  if (norm3(w) <= deadband_[0]) w[0] = w[1] = w[2] = 0.0;
  if (norm3(w + 3) <= deadband_[1]) w[3] = w[4] = w[5] = 0.0;
}

// _anti_windup, eqs. (30), (31): the admittance state becomes the projection of the command
void Controller::anti_windup() {
  const ReferenceKinematics& kin = *blocks.stage->blocks.kin;
  if (!accurate)
    blocks.plain->overwrite(kin.position.data(), kin.rotation.data(), kin.twist.data());
  else if (motion == MOTION_TRANSLATION)
    blocks.translation->overwrite_from_position(kin.position.data(), kin.twist.data());
  else if (motion == MOTION_ROTATION)
    blocks.rotation->overwrite_from_orientation(kin.rotation.data(), kin.twist.data() + 3);
}

}  // namespace leadthrough
