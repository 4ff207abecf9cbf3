"""The simulated robot's joint servo: an industrial axis controller on motor-side terms.

Each joint is a geared axis: a motor whose rotor inertia, reflected through the gear, is the
joint's armature (part of the inertia B, so a wrist is not the few 1e-3 kg m^2 of its link
alone), driven by a cascade with integral action, decoupled by the nominal inertia at the
reference so that every mode of the arm has the loops' bandwidth (a fixed per-joint gain
would be unstable in the arm's light modes, e.g. two parallel joints turning opposite ways):

    v_cmd = clip(qd_ref + k_p (q_ref - q), -qd_max, qd_max)              position loop [1/s]
    a     = w (v_cmd - qd) + 3 w^2 / 16 int(v_cmd - qd) dt               velocity loop (PI)
    tau   = B(q_ref) a + G(q_ref) + B(q_ref) qdd_ref                      [N m], model feed-forward
    tau    clipped at the effort limit (the integrator stops winding while it is, and tracks
           the acceleration the clipped torque delivers: back-calculation at k_i / k_v)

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
import pinocchio as pin

from ..robot.model import RobotModel

POSITION_LOOP_SHARE = 0.25  # k_p = share * w
INTEGRAL_SHARE = 0.1875     # K_i / J = share * w^2 (PI zero at 3 w / 16)
try:  # np.clip's ufunc, without its Python wrapper (numpy 2 moved numpy.core to numpy._core)
    from numpy._core.umath import clip as _clip
except ImportError:  # numpy 1.26, inside the pinned range
    from numpy.core.umath import clip as _clip


class JointServo:
    """Args: model (the controller's nominal model: the feed-forward and the axis inertias are
    what a robot vendor's drive knows), bandwidth_hz [Hz] of the velocity loops, dt [s] the
    servo's period.

    ``steps_ahead``: how many servo periods follow each :meth:`set_reference` (the plant steps
    of a control cycle). The interpolated references of those periods, at the times
    ``t, t + dt, ...`` that the simulator will reach, are computed once per reference (one
    vectorised pass, the same arithmetic element by element), so a period's :meth:`torque`
    only closes the loops; a period at any other time computes its reference itself.
    ``tabulate = False``: no table, every period computes its reference (the same bits; the
    compiled plant period, sim/native_period.py, does so).
    """

    def __init__(self, model: RobotModel, bandwidth_hz: float, dt: float, steps_ahead: int = 1):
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
        self.t_ref = 0.0
        self._vcmd = np.zeros(n)
        self._kp = np.full(n, self.kp)  # (numpy multiplies by an array faster than by a Python float)
        self._gains = np.array([[self.kv], [self.ki * self.dt]])  # velocity error -> (a, integral step)
        # two (2, n) buffers, used in turn: row 0 the loop's acceleration, row 1 the next integral;
        # ``integral`` is row 1 of the one used last
        self._buffers = tuple((b, b[0], b[1]) for b in (np.zeros((2, n)), np.zeros((2, n))))
        self._turn = 0
        self.integral = self._buffers[1][2]  # [rad/s^2] k_i int(v_cmd - qd) dt
        self._step = np.zeros(n)
        self._clipped = np.zeros(n)
        self._pos = np.zeros(n)
        self._vel = np.zeros(n)
        self._ff = np.zeros(n)
        self._pin_data = model.new_data()  # the servo's own Pinocchio workspace
        self.steps_ahead = steps_ahead
        self.tabulate = True

    @property
    def steps_ahead(self) -> int:
        return self._steps_ahead

    @steps_ahead.setter
    def steps_ahead(self, steps: int) -> None:
        steps = int(steps)
        if steps < 1:
            raise ValueError(f"JointServo.steps_ahead = {steps}: must be >= 1")
        self._steps_ahead = steps
        n = self.q_ref.size
        # rows [0, steps): qd_ref + qdd_ref lag / 2, then (times lag, plus q_ref) the position;
        # rows [steps, 2 steps): qd_ref + qdd_ref lag, the velocity
        self._table = np.zeros((2 * steps, n))
        self._coefficients = np.zeros((2 * steps, 1))  # lag / 2, then lag [s]
        self._positions = self._table[:steps]
        self._lag_column = self._coefficients[steps:]
        self._rows = [(self._table[i], self._table[steps + i]) for i in range(steps)]
        self._lags: list[float] = []
        self._next = 0

    def reset(self) -> None:
        self.integral[:] = 0.0

    def set_reference(self, t: float, q_ref: np.ndarray, qd_ref: np.ndarray,
                      qdd_ref: np.ndarray | None = None) -> None:
        """Follow q_ref [rad] + qd_ref [rad/s] tau + qdd_ref [rad/s^2] tau^2 / 2 from time t [s];
        feed-forward the nominal G(q_ref) + B(q_ref) qdd_ref."""
        self.q_ref[:] = q_ref
        self.qd_ref[:] = qd_ref
        self.t_ref = t
        model = self.model
        # G(q_ref) and B(q_ref) as model.gravity and model.mass_matrix compute them, in the
        # servo's own workspace; the binding returns new arrays (B full symmetric): kept as they are
        config = model.configuration(self.q_ref)
        self.tau_ff = pin.computeGeneralizedGravity(model.pin_model, self._pin_data, config)
        self.B_ref = pin.crba(model.pin_model, self._pin_data, config)
        if qdd_ref is None:
            self.qdd_ref[:] = 0.0
        else:
            self.qdd_ref[:] = qdd_ref
            np.matmul(self.B_ref, self.qdd_ref, out=self._ff)
            self.tau_ff += self._ff
        if self.tabulate:
            self._prepare(t)
        else:
            self._lags = []
            self._next = 0

    def _prepare(self, t: float) -> None:
        """The interpolated references at the next ``steps_ahead`` servo times t, t + dt, ...
        (the simulator's clock adds dt each step), element by element as :meth:`_reference`
        computes them (a period at another time is not looked up here)."""
        lags = []
        ts = t
        for _ in range(self._steps_ahead):
            lags.append(ts - t)
            ts = ts + self.dt
        if lags != self._lags:  # (nearly always the last period's: the column is kept)
            self._coefficients[:, 0] = [0.5 * lag for lag in lags] + lags
        self._lags = lags
        self._next = 0
        table, positions = self._table, self._positions
        np.multiply(self.qdd_ref, self._coefficients, out=table)
        table += self.qd_ref
        positions *= self._lag_column
        positions += self.q_ref

    def _reference(self, lag: float) -> tuple[np.ndarray, np.ndarray]:
        """The quadratic hold at ``lag`` [s] after the reference: (q [rad], qd [rad/s])."""
        pos, vel = self._pos, self._vel
        np.multiply(self.qdd_ref, 0.5 * lag, out=pos)
        pos += self.qd_ref
        pos *= lag
        pos += self.q_ref
        np.multiply(self.qdd_ref, lag, out=vel)
        vel += self.qd_ref
        return pos, vel

    def torque(self, t: float, q: np.ndarray, qd: np.ndarray, out: np.ndarray) -> np.ndarray:
        """The motor torques [N m] at time t [s] for the joint state (q, qd), into ``out``;
        advances the integrators by one servo period."""
        vcmd = self._vcmd
        lag = t - self.t_ref
        i = self._next
        if i < len(self._lags) and lag == self._lags[i]:
            pos, vel = self._rows[i]
            self._next = i + 1
        else:
            pos, vel = self._reference(lag)
        # position loop on the interpolated reference, velocity command within the limit
        np.subtract(pos, q, out=vcmd)
        vcmd *= self._kp
        vcmd += vel
        _clip(vcmd, self._qd_lo, self._qd_hi, out=vcmd)
        vcmd -= qd  # the velocity error
        buf, acc, following = self._buffers[self._turn]
        integral = self.integral  # (row 1 of the other buffer)
        np.multiply(vcmd, self._gains, out=buf)  # kv (v_cmd - qd), and the step ki dt (v_cmd - qd)
        np.add(buf, integral, out=buf)  # a = kv (v_cmd - qd) + integral; integral + step
        np.dot(self.B_ref, acc, out=out)
        out += self.tau_ff
        clipped = self._clipped
        _clip(out, self._tau_lo, self._tau_hi, out=clipped)
        self._turn = 1 - self._turn
        self.integral = following
        if clipped.tobytes() == out.tobytes():  # within the effort limits (or NaN): nothing is clipped
            return out
        # conditional integration: no winding further into a saturated torque
        step = self._step
        np.multiply(vcmd, self.ki * self.dt, out=step)
        saturated = ((out > self._tau_hi) & (step > 0.0)) | ((out < self._tau_lo) & (step < 0.0))
        step[saturated] = 0.0
        np.add(integral, step, out=following)
        # back-calculation: the integrators track the acceleration the clipped torque delivers
        delivered = np.linalg.solve(self.B_ref, clipped - self.tau_ff)
        following += (self.ki / self.kv * self.dt) * (delivered - acc)
        np.minimum(out, self._tau_hi, out=out)
        np.maximum(out, self._tau_lo, out=out)
        return out
