"""The simulated robot's joint servo: an industrial axis controller on motor-side terms.

Each joint is a geared axis: a motor whose rotor inertia, reflected through the gear, is the
joint's armature (part of the inertia B, so a wrist is not the few 1e-3 kg m^2 of its link
alone), driven by a cascade with integral action, decoupled by the nominal inertia at the
reference so that every mode of the arm has the loops' bandwidth (a fixed per-joint gain
would be unstable in the arm's light modes, e.g. two parallel joints turning opposite ways):

    v_cmd = clip(qd_ref + k_p (q_ref - q), -qd_max, qd_max)              position loop [1/s]
    a     = w (v_cmd - qd) + 3 w^2 / 16 int(v_cmd - qd) dt               velocity loop (PI)
    tau   = B(q_ref) a + G(q_ref) + B(q_ref) qdd_ref                      [N m], model feed-forward
    tau    clipped at the effort limit (the integrator stops winding while it is)

with k_p = w / 4 for the velocity loop's bandwidth w = 2 pi ``bandwidth_hz``: closed-loop
poles at -0.42 w +- 0.36 w j and -0.15 w (damping >= 0.76). The slow real pole sets how fast a
changing disturbance is rejected: a disturbance acceleration that ramps at r [rad/s^3] (static
friction in its transition as a joint slows, Coriolis as the speeds change) leaves a joint
r / (k_i k_p) behind, 21 r / w^3. With the integral at w^2 / 8 (poles -0.44 w +- 0.28 w j,
-0.11 w) that was 32 r / w^3, and the joints' different lags bent the tool's path by
0.11-0.16 mm while an axis motion slowed down (campaign seeds 1006, 1064, 1070, 1078; the
commanded path stayed within 2 um of the axis). At w^2 / 4 (damping 0.69) the TALOS arm's
3 N m wrist, overpowered by a push twice as hard as normal, ran away to its velocity limit
(tests/test_arms.py). The velocity command never exceeds
the joint's velocity limit, and the integral action holds a constant disturbance with no
steady deflection. Between two controller cycles the servo follows the quadratic hold of the
references, eqs. (28), (29): ``q_ref + qd_ref tau + qdd_ref tau^2 / 2``.
"""

from __future__ import annotations

import numpy as np

from ..robot.model import RobotModel

POSITION_LOOP_SHARE = 0.25  # k_p = share * w
INTEGRAL_SHARE = 0.1875     # K_i / J = share * w^2 (PI zero at 3 w / 16)


class JointServo:
    """Args: model (the controller's nominal model: the feed-forward and the axis inertias are
    what a robot vendor's drive knows), bandwidth_hz [Hz] of the velocity loops, dt [s] the
    servo's period."""

    def __init__(self, model: RobotModel, bandwidth_hz: float, dt: float):
        n = model.n
        self.model = model
        self.dt = dt
        omega = 2.0 * np.pi * bandwidth_hz
        self.kv = omega                                  # [1/s] velocity loop
        self.ki = INTEGRAL_SHARE * omega ** 2            # [1/s^2] its integral action
        self.kp = POSITION_LOOP_SHARE * omega            # [1/s] position loop
        self._qd_hi = np.array(model.qd_max)
        self._qd_lo = -self._qd_hi
        self._tau_hi = np.array(model.tau_max)
        self._tau_lo = -self._tau_hi
        self.B_ref = np.zeros((n, n))
        self.tau_ff = np.zeros(n)
        self.q_ref = np.zeros(n)
        self.qd_ref = np.zeros(n)
        self.qdd_ref = np.zeros(n)
        self.integral = np.zeros(n)  # [rad/s^2] k_i int(v_cmd - qd) dt
        self.t_ref = 0.0
        self._vcmd = np.zeros(n)
        self._acc = np.zeros(n)
        self._tmp = np.zeros(n)
        self._step = np.zeros(n)

    def reset(self) -> None:
        self.integral[:] = 0.0

    def set_reference(self, t: float, q_ref: np.ndarray, qd_ref: np.ndarray,
                      qdd_ref: np.ndarray | None = None) -> None:
        """Follow q_ref [rad] + qd_ref [rad/s] tau + qdd_ref [rad/s^2] tau^2 / 2 from time t [s];
        feed-forward the nominal G(q_ref) + B(q_ref) qdd_ref."""
        self.q_ref[:] = q_ref
        self.qd_ref[:] = qd_ref
        self.t_ref = t
        self.tau_ff[:] = self.model.gravity(self.q_ref)
        self.B_ref[:] = self.model.mass_matrix(self.q_ref)
        if qdd_ref is None:
            self.qdd_ref[:] = 0.0
        else:
            self.qdd_ref[:] = qdd_ref
            self.tau_ff += self.B_ref @ self.qdd_ref

    def torque(self, t: float, q: np.ndarray, qd: np.ndarray, out: np.ndarray) -> np.ndarray:
        """The motor torques [N m] at time t [s] for the joint state (q, qd), into ``out``;
        advances the integrators by one servo period."""
        vcmd, tmp = self._vcmd, self._tmp
        lag = t - self.t_ref
        # position loop on the interpolated reference, velocity command within the limit
        np.multiply(self.qdd_ref, 0.5 * lag, out=tmp)
        tmp += self.qd_ref
        tmp *= lag
        np.add(self.q_ref, tmp, out=vcmd)
        vcmd -= q
        vcmd *= self.kp
        np.multiply(self.qdd_ref, lag, out=tmp)
        tmp += self.qd_ref
        vcmd += tmp
        np.clip(vcmd, self._qd_lo, self._qd_hi, out=vcmd)
        vcmd -= qd  # the velocity error
        acc = self._acc
        np.multiply(vcmd, self.kv, out=acc)
        acc += self.integral
        np.dot(self.B_ref, acc, out=out)
        out += self.tau_ff
        np.multiply(vcmd, self.ki * self.dt, out=self._step)
        # conditional integration: no winding further into a saturated torque
        saturated = ((out > self._tau_hi) & (self._step > 0.0)) | ((out < self._tau_lo) & (self._step < 0.0))
        self._step[saturated] = 0.0
        self.integral += self._step
        np.minimum(out, self._tau_hi, out=out)
        np.maximum(out, self._tau_lo, out=out)
        return out
