#include "plant_period.hpp"

#include <cmath>
#include <csetjmp>
#include <cstdio>
#include <cstring>
#include <stdexcept>
#include <type_traits>

namespace leadthrough {
namespace {
constexpr int kRowMajor = 101;  // CBLAS_ORDER, CBLAS_TRANSPOSE
constexpr int kNoTrans = 111;

// numpy's clip of a float (clip.cpp: NaN passes, then max(x, lo) and min(., hi) as a > b ? a : b)
inline double np_clip(double x, double lo, double hi) {
  if (std::isnan(x)) return x;
  const double m = x > lo ? x : lo;
  return m < hi ? m : hi;
}
// np.minimum / np.maximum against a limit that is never NaN: a NaN passes
inline double np_minimum(double a, double b) { return (std::isnan(a) || a < b) ? a : b; }
inline double np_maximum(double a, double b) { return (std::isnan(a) || a > b) ? a : b; }

// MuJoCo's errors inside a period come back here instead of ending the process: a thread-local
// log handler jumps back to guarded() (mujoco's Python bindings catch them the same way, since
// no C++ exception may unwind through MuJoCo's C frames); other messages go on as before.
thread_local std::jmp_buf error_jump;
thread_local char error_message[1200];
thread_local mjfLogHandler forward_handler = nullptr;

void on_mujoco_message(const mjLogMessage* msg) {
  if (msg->level != mjLOG_ERROR) {
    if (forward_handler != nullptr) forward_handler(msg);
    return;
  }
  if (msg->func != nullptr)
    std::snprintf(error_message, sizeof error_message, "%s: %s", msg->func, msg->subject);
  else
    std::snprintf(error_message, sizeof error_message, "%s", msg->subject);
  std::longjmp(error_jump, 1);
}

// body() with MuJoCo's errors turned into MujocoError. Between setjmp and a jump back there is
// no object with a destructor (body's frames are the period's plain loops and MuJoCo's C).
// A period run from inside another one's MuJoCo callback (through Python) saves the outer
// one's jump point and gives it back on every exit.
template <class Body>
auto guarded(const Functions& f, Body&& body) -> decltype(body()) {
  static_assert(std::is_trivially_destructible_v<decltype(body())>);
  std::jmp_buf outer;
  std::memcpy(outer, error_jump, sizeof(std::jmp_buf));
  const mjfLogHandler previous = f.set_tls_log_handler(&on_mujoco_message);
  const mjfLogHandler forward_before = forward_handler;
  forward_handler = previous != nullptr ? previous : f.global_log_handler();
  const auto restore = [&] {
    forward_handler = forward_before;
    f.set_tls_log_handler(previous);
    std::memcpy(error_jump, outer, sizeof(std::jmp_buf));
  };
  if (setjmp(error_jump) == 0) {
    try {
      auto result = body();
      restore();
      return result;
    } catch (...) {
      restore();
      throw;
    }
  }
  restore();
  throw MujocoError(error_message);
}
}  // namespace

PlantPeriod::PlantPeriod(const mjModel* m, mjData* d, int n, int steps, int tcp_body, bool noisy,
                         bool has_obstacles, const PlantBuffers& buffers, const Functions& functions)
    : m_(m), d_(d), n_(n), steps_(steps), tcp_body_(tcp_body), noisy_(noisy), has_obstacles_(has_obstacles),
      b_(buffers), f_(functions),
      pos_(n), vel_(n), error_(n), acc_(n), following_(n), clipped_(n), lu_(n * n), delivered_(n), pivots_(n) {}

// JointServo.torque at time t into ctrl, advancing the integral.
void PlantPeriod::torque(double t, double t_ref, const double* B, const double* tau_ff, double* integral) {
  const int n = n_;
  const double lag = t - t_ref;
  const double* pos;
  const double* vel;
  if (next_ < prepared_ && lag == b_.lags[next_]) {
    pos = b_.table + next_ * n;
    vel = b_.table + (steps_ + next_) * n;
    ++next_;
  } else {  // JointServo._reference
    const double half = 0.5 * lag;
    for (int j = 0; j < n; ++j) {
      pos_[j] = ((b_.qdd_ref[j] * half + b_.qd_ref[j]) * lag) + b_.q_ref[j];
      vel_[j] = b_.qdd_ref[j] * lag + b_.qd_ref[j];
    }
    pos = pos_.data();
    vel = vel_.data();
  }
  const double* q = b_.qpos;
  const double* qd = b_.qvel;
  double* e = error_.data();
  for (int j = 0; j < n; ++j) {
    double v = (pos[j] - q[j]) * b_.kp;
    v = v + vel[j];
    e[j] = np_clip(v, b_.qd_lo[j], b_.qd_hi[j]) - qd[j];
    acc_[j] = e[j] * b_.kv + integral[j];
    following_[j] = e[j] * b_.ki_dt + integral[j];
  }
  double* out = b_.ctrl;
  f_.dgemv(kRowMajor, kNoTrans, n, n, 1.0, B, n, acc_.data(), 1, 0.0, out, 1);
  bool clipped = false;
  for (int j = 0; j < n; ++j) {
    out[j] = out[j] + tau_ff[j];
    clipped_[j] = np_clip(out[j], b_.tau_lo[j], b_.tau_hi[j]);
    clipped = clipped || std::memcmp(&clipped_[j], &out[j], sizeof(double)) != 0;
  }
  if (!clipped) {
    std::memcpy(integral, following_.data(), n * sizeof(double));
    return;
  }
  // conditional integration: no winding further into a saturated torque
  for (int j = 0; j < n; ++j) {
    double s = e[j] * b_.ki_dt;
    if ((out[j] > b_.tau_hi[j] && s > 0.0) || (out[j] < b_.tau_lo[j] && s < 0.0)) s = 0.0;
    integral[j] = integral[j] + s;
  }
  // back-calculation: np.linalg.solve(B, clipped - tau_ff) as numpy does it (B copied to
  // column order, LAPACK dgesv), then the integrators track the delivered acceleration
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) lu_[j * n + i] = B[i * n + j];
    delivered_[i] = clipped_[i] - tau_ff[i];
  }
  const int64_t size = n, one = 1;
  int64_t info = 0;
  f_.dgesv(&size, &one, lu_.data(), &size, pivots_.data(), delivered_.data(), &size, &info);
  if (info != 0) throw std::runtime_error("Singular matrix (the servo's B in the back-calculation)");
  for (int j = 0; j < n; ++j) {
    integral[j] = integral[j] + b_.back * (delivered_[j] - acc_[j]);
    out[j] = np_maximum(np_minimum(out[j], b_.tau_hi[j]), b_.tau_lo[j]);
  }
}

PeriodResult PlantPeriod::run(const double* wrenches, const uint8_t* reset, const double* B, const double* tau_ff,
                              double* integral, double t_ref, int prepared, const double* noise, bool disturbed) {
  return guarded(f_, [&] { return steps(wrenches, reset, B, tau_ff, integral, t_ref, prepared, noise, disturbed); });
}

double PlantPeriod::tcp_state(double synced_time, double* position, double* rotation, double* twist) {
  return guarded(f_, [&] { return sync_tcp(synced_time, position, rotation, twist); });
}

PeriodResult PlantPeriod::steps(const double* wrenches, const uint8_t* reset, const double* B, const double* tau_ff,
                              double* integral, double t_ref, int prepared, const double* noise,
                              bool disturbed) {
  const int n = n_;
  const int last = steps_ - 1;
  const double* force = b_.wrench;
  const double* moment = b_.wrench + 3;
  PeriodResult result;
  bool pushing = false;
  next_ = 0;
  prepared_ = prepared < steps_ ? prepared : steps_;
  for (int sub = 0; sub < steps_; ++sub) {
    if (reset[sub]) {  // Plant.set_wrench
      pushing = false;
      for (int i = 0; i < 6; ++i) {
        b_.wrench[i] = wrenches[6 * sub + i];
        pushing = pushing || b_.wrench[i] != 0.0;  // (NaN counts, as in np.count_nonzero)
      }
      if (!(pushing || disturbed)) {
        std::memset(d_->qfrc_applied, 0, m_->nv * sizeof(mjtNum));
        std::memset(b_.tau_ext_true, 0, n * sizeof(double));
      }
    }
    torque(d_->time, t_ref, B, tau_ff, integral);
    const bool measure = sub == last;
    if (measure || !noisy_) std::memcpy(b_.tau_cmd, b_.ctrl, n * sizeof(double));
    if (pushing || disturbed) {
      std::memset(d_->qfrc_applied, 0, m_->nv * sizeof(mjtNum));
      if (pushing) f_.apply_ft(m_, d_, force, moment, d_->xpos + 3 * tcp_body_, tcp_body_, d_->qfrc_applied);
      if (disturbed)
        for (int j = 0; j < n; ++j) b_.applied[j] += b_.joint_torque[j];
      std::memcpy(b_.tau_ext_true, b_.applied, n * sizeof(double));
    }
    f_.step(m_, d_);
    if (noisy_ && measure) {
      const double* k = noise + sub * 3 * n;
      for (int j = 0; j < n; ++j) {
        b_.q_meas[j] = b_.qpos[j] + k[j];
        b_.qd_meas[j] = b_.qvel[j] + k[n + j];
        b_.tau_meas[j] = b_.tau_cmd[j] + k[2 * n + j];
      }
    }
    int contacts = 0;
    if (has_obstacles_ && d_->ncon) {
      for (int i = 0; i < d_->ncon; ++i) {
        const mjContact& c = d_->contact[i];
        const bool a = c.geom[0] >= 0 && b_.obstacle_geom[c.geom[0]];
        const bool o = c.geom[1] >= 0 && b_.obstacle_geom[c.geom[1]];
        if (a != o && c.dist < 0.0) ++contacts;
      }
    }
    result.contact_steps += contacts > 0;
    result.last_contacts = contacts;
  }
  bool ok = true;
  for (int j = 0; j < n; ++j)
    ok = ok && std::fabs(b_.qpos[j]) <= b_.state_bound[j] && std::fabs(b_.qvel[j]) <= b_.state_bound[n + j] &&
         std::fabs(b_.qacc[j]) <= b_.state_bound[2 * n + j];
  result.state_ok = ok;
  result.next = next_;
  result.pushing = pushing;
  return result;
}

double PlantPeriod::sync_tcp(double synced_time, double* position, double* rotation, double* twist) {
  if (synced_time != d_->time) {
    f_.kinematics(m_, d_);
    f_.com_pos(m_, d_);
    f_.com_vel(m_, d_);
  }
  std::memcpy(position, d_->xpos + 3 * tcp_body_, 3 * sizeof(double));
  std::memcpy(rotation, d_->xmat + 9 * tcp_body_, 9 * sizeof(double));
  mjtNum velocity[6];  // (angular, linear)
  // XBODY: at the TCP body's frame, not at its centre of mass (plant.py, tcp_twist_into)
  f_.object_velocity(m_, d_, mjOBJ_XBODY, tcp_body_, velocity, 0);
  std::memcpy(twist, velocity + 3, 3 * sizeof(double));
  std::memcpy(twist + 3, velocity, 3 * sizeof(double));
  return d_->time;
}

}  // namespace leadthrough
