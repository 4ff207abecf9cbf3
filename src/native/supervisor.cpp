// The safety supervisor (supervisor.hpp); every method names the supervisor.py method it mirrors.
#include "supervisor.hpp"

#include <algorithm>
#include <cmath>

namespace leadthrough {

namespace {
std::vector<double> copy(const double* x, int size) { return std::vector<double>(x, x + size); }

// x ** 2 of a numpy float64 scalar: libm's pow (not always x * x, which is correctly rounded: they
// differ in ~1e-3 of the cases); the volatile exponent keeps the compiler from making it x * x
double numpy_square(double x) {
  static volatile double two = 2.0;
  return std::pow(x, two);
}

// numpy's argmax: the first NaN if there is one, else the first maximum
int argmax(const double* x, int size) {
  int best = 0;
  for (int i = 0; i < size; ++i) {
    if (std::isnan(x[i])) return i;
    if (x[i] > x[best]) best = i;
  }
  return best;
}
}  // namespace

Supervisor::Supervisor(int n_, const SupervisorLimits& l, int event_capacity)
    : n(n_), last_q(n_, 0.0), near(n_, 0), center_(copy(l.q_center, n_)), half_(copy(l.half_range, 3 * n_)),
      q_min_(copy(l.q_min, n_)), q_max_(copy(l.q_max, n_)), warn_min_(copy(l.warn_min, n_)),
      warn_max_(copy(l.warn_max, n_)), qd_limit_(copy(l.qd_limit, n_)), tau_limit_(copy(l.tau_limit, n_)),
      jump_rate_(copy(l.jump_rate, n_)), buf_(3 * n_, 0.0), step_(n_, 0.0), allowed_(n_, 0.0), dt_(l.dt),
      deadline_(l.deadline), max_force_(l.max_force), max_moment_(l.max_moment), slack_(l.jump_slack),
      warning_(l.warning), bad_sample_limit_(l.bad_sample_limit), overrun_limit_(l.overrun_limit),
      events_(event_capacity > 0 ? event_capacity : 1) {
  reset(nullptr, false, 0.0);
}

// Supervisor.reset: clear every latch (the explicit reset of a protective stop)
void Supervisor::reset(const double* q, bool has_t, double t) {
  stopped = false;
  stop_cause = -1;
  bad_samples = 0;
  overruns = 0;
  missed = false;
  has_last_t = has_good_t = has_t;
  last_t = good_t = has_t ? t : 0.0;
  sample_ok = true;
  has_last = q != nullptr;
  if (q != nullptr) std::copy(q, q + n, last_q.begin());
  std::fill(near.begin(), near.end(), 0);
}

// Supervisor.check_measurement (the sample is well formed: malformed() otherwise)
int Supervisor::check_measurement(double t, const double* q, const double* qd, const double* tau) {
  sample_ok = false;
  if (has_last_t && t <= last_t) {
    SupervisorEvent e;
    e.kind = SUP_STALE;
    e.last_t = last_t;
    return bad(t, e);
  }
  // late: checked before the sample itself (supervisor.py)
  if (has_last && has_last_t && std::isfinite(t) && t - last_t > 1.5 * dt_) {
    SupervisorEvent e;
    e.kind = SUP_MISSED_SAMPLES;
    // int(round(x)): round half to even, as std::nearbyint in the default rounding mode
    e.missed = static_cast<long long>(std::nearbyint(std::min((t - last_t) / dt_, 1e12))) - 1;
    push(t, e);
    missed = true;
  }
  // one buffer of |signal - centre| - half range over q, qd and tau: all <= 0 means finite and
  // in range (NaN and inf fail the test)
  bool in_range = true;
  for (int i = 0; i < n; ++i) buf_[i] = std::fabs(q[i] - center_[i]) - half_[i];
  for (int i = 0; i < n; ++i) buf_[n + i] = std::fabs(qd[i]) - half_[n + i];
  for (int i = 0; i < n; ++i) buf_[2 * n + i] = std::fabs(tau[i]) - half_[2 * n + i];
  for (int i = 0; i < 3 * n; ++i) in_range = in_range && buf_[i] <= 0.0;
  if (!(in_range && std::isfinite(t))) {
    int signals = 0;
    for (int i = 0; i < n; ++i) {
      if (!std::isfinite(q[i])) signals |= SUP_SIGNAL_Q;
      if (!std::isfinite(qd[i])) signals |= SUP_SIGNAL_QD;
      if (!std::isfinite(tau[i])) signals |= SUP_SIGNAL_TAU;
    }
    if (signals != 0 || !std::isfinite(t)) {
      SupervisorEvent e;
      e.kind = SUP_NON_FINITE;
      e.signals = signals;
      const int outcome = bad(t, e);
      arrived(t);
      return outcome;
    }
    arrived(t);
    SupervisorEvent e;
    e.kind = SUP_OUT_OF_RANGE;
    e.joint = first_bad(q, qd, tau);
    return stop_with(t, e);
  }
  int outcome = SUP_CONTINUE;
  if (has_last) {
    const double since = since_good(t);
    bool no_jump = true;
    for (int i = 0; i < n; ++i) {
      step_[i] = std::fabs(q[i] - last_q[i]);
      allowed_[i] = jump_rate_[i] * since;
      allowed_[i] += slack_;
      no_jump = no_jump && step_[i] <= allowed_[i];
    }
    if (!no_jump) {
      for (int i = 0; i < n; ++i) buf_[i] = step_[i] - allowed_[i];  // buf_ is not read again
      SupervisorEvent e;
      e.kind = SUP_JUMP;
      e.joint = argmax(buf_.data(), n);
      e.step = step_[e.joint];
      outcome = bad(t, e);
      arrived(t);
      return outcome;
    }
  }
  if (missed) {
    missed = false;
    outcome = SUP_BRAKE;
  }
  sample_ok = true;
  bad_samples = 0;
  has_last_t = has_good_t = true;
  last_t = good_t = t;
  std::copy(q, q + n, last_q.begin());
  has_last = true;
  // near a position limit: |q - centre| > half range - warning margin (buf_[:n] holds
  // |q - centre| - half range)
  double q_worst = buf_[0];
  for (int i = 1; i < n; ++i) q_worst = std::max(q_worst, buf_[i]);
  if (n > 0 && q_worst > -warning_)
    limits(t, q);
  else
    std::fill(near.begin(), near.end(), 0);
  return stopped ? SUP_PROTECTIVE_STOP : outcome;
}

int Supervisor::malformed(double t) {
  sample_ok = false;
  SupervisorEvent e;
  e.kind = SUP_MALFORMED;
  return bad(t, e);
}

// Supervisor.check_wrench: |force| > max_force or |moment| > max_moment (NaN too) is a collision
int Supervisor::check_wrench(double t, const double* w) {
  const double force = std::sqrt(numpy_square(w[0]) + numpy_square(w[1]) + numpy_square(w[2]));
  const double moment = std::sqrt(numpy_square(w[3]) + numpy_square(w[4]) + numpy_square(w[5]));
  if (!(force <= max_force_ && moment <= max_moment_)) {
    SupervisorEvent e;
    e.kind = SUP_EXCESSIVE_WRENCH;
    e.force = force;
    e.moment = moment;
    return stop_with(t, e);
  }
  return stopped ? SUP_PROTECTIVE_STOP : SUP_CONTINUE;
}

// Supervisor.check_cycle: overrun_limit overruns of the deadline in a row brake
int Supervisor::check_cycle(double t, double cycle_time) {
  if (cycle_time > deadline_) {
    overruns += 1;
    SupervisorEvent e;
    e.kind = SUP_DEADLINE_OVERRUN;
    e.cycle_time = cycle_time;
    e.consecutive = overruns;
    push(t, e);
    if (overruns >= overrun_limit_) return SUP_BRAKE;
  } else {
    overruns = 0;
  }
  return SUP_CONTINUE;
}

// Supervisor.stop called from outside (the controller): a cause and, optionally, the adapter's info
int Supervisor::stop(double t, int cause, int note_index) {
  SupervisorEvent e;
  e.kind = cause;
  e.note = note_index;
  return stop_with(t, e);
}

// Supervisor.note
bool Supervisor::note(double t, int kind, int note_index) {
  SupervisorEvent e;
  e.kind = kind;
  e.note = note_index;
  const bool room = count_ < capacity();
  push(t, e);
  return room;
}

// Supervisor.note(t, kind, status=..., slack=...) of the controller (controller.py, step)
void Supervisor::note_motion(double t, int kind, int motion_status, double slack) {
  SupervisorEvent e;
  e.kind = kind;
  e.motion_status = motion_status;
  e.slack = slack;
  push(t, e);
}

// Supervisor.stop: latches; only the first stop raises an event
int Supervisor::stop_with(double t, SupervisorEvent e) {
  if (!stopped) {
    stopped = true;
    stop_cause = e.kind;
    e.outcome = SUP_EVENT_PROTECTIVE_STOP;
    push(t, e);
  }
  return SUP_PROTECTIVE_STOP;
}

// Supervisor._bad: a held sample; bad_sample_limit of them in a row stop (e: the hold event)
int Supervisor::bad(double t, SupervisorEvent e) {
  bad_samples += 1;
  if (bad_samples == 1) {
    e.outcome = SUP_EVENT_HOLD;
    push(t, e);
  }
  if (bad_samples >= bad_sample_limit_) {
    SupervisorEvent s;
    s.kind = e.kind;
    s.consecutive = bad_samples;
    return stop_with(t, s);
  }
  if (stopped) return SUP_PROTECTIVE_STOP;
  return missed ? SUP_BRAKE : SUP_HOLD;
}

// Supervisor._since_good: capped so an absurd time stamp cannot overflow the allowed step
double Supervisor::since_good(double t) const { return has_good_t ? std::min(t - good_t, 1e6) : dt_; }

// Supervisor._arrived: a held sample still arrived on time (q stays the last good)
void Supervisor::arrived(double t) {
  if (std::isfinite(t) && (!has_last_t || t > last_t)) {
    has_last_t = true;
    last_t = t;
  }
}

// Supervisor._limits: joint_near_limit once per entry into the warning band
void Supervisor::limits(double t, const double* q) {
  for (int j = 0; j < n; ++j) {
    const unsigned char now = (q[j] < warn_min_[j]) || (q[j] > warn_max_[j]);
    if (now && !near[j]) {
      SupervisorEvent e;
      e.kind = SUP_JOINT_NEAR_LIMIT;
      e.joint = j;
      e.q = q[j];
      push(t, e);
    }
    near[j] = now;
  }
}

// Supervisor._first_bad: the first joint out of range (numpy argmax of the bad mask)
int Supervisor::first_bad(const double* q, const double* qd, const double* tau) const {
  for (int j = 0; j < n; ++j)
    if (q[j] < q_min_[j] || q[j] > q_max_[j] || std::fabs(qd[j]) > qd_limit_[j] || std::fabs(tau[j]) > tau_limit_[j])
      return j;
  return 0;
}

// Supervisor._event: a non-finite time stamp dates the event by the last good one
void Supervisor::push(double t, SupervisorEvent e) {
  if (!std::isfinite(t)) t = has_last_t ? last_t : 0.0;
  e.t = t;
  if (count_ < capacity()) {
    events_[count_++] = e;
  } else {
    if (dropped_ == 0) dropped_t_ = t;
    ++dropped_;
  }
}

}  // namespace leadthrough
