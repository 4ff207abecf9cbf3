"""Effort-limit rows of the motion QP (26) and the redundancy QP (27): references the joints
can follow.

The joint servo follows the references only while it has the torque for it. The torque a
joint needs to give the references' acceleration u [rad/s^2] is eq. (1) solved for tau,

    tau = B(q) u + C(q, qd) qd + G(q) + F(qd) - tau_ext            [N m]

and the rows keep it inside the effort limits less a margin for the servo's feedback:

    tau_lo - c <= B(q) u <= tau_hi - c,    c = C qd + G + F - r,   tau_hi = -tau_lo = (1 - m) tau_max

with B, C, G, F of the observer's model at the references (q_ref, qd_ref) and r the observer's
untared residual (eq. 7), the estimate of tau_ext (it also holds the model's error, which is
torque the servo must give too). Without them a reference that brakes at a joint's
acceleration limit against the operator's push asks for more than the joint has: TALOS's
shoulder (arm_left_2, 22.3 N m), braking out of Translate Y at 2 rad/s^2 with 12.5 N m of
gravity and 8.2 N m of push, needed 23.6 N m; it lagged its reference by 4.4 mrad, and the
next axis started from the commanded pose while the tool caught up across it (campaign seed
10274: 34 cycles up to 0.99 mm off the axis).

Feasibility: the rows alone never empty the joint bounds (26c): each row's bounds are widened
to hold the torque of ``u_hold = clip(0, u_inf, u_sup)`` (keep the current joint velocities,
or the bounds' nearest point to it), so when the push itself overpowers a joint (c beyond
the limit) the rows ask for no more than holding. Where the rows and the CLIK equality (26b)
have no common point the motion QP is solved again without them
(:meth:`~leadthrough.motion.motion_qp.MotionQP.solve`), so they never cause a relaxed or
braking cycle; (27) keeps them only when (26)'s u0 satisfied them (:attr:`held`).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..robot.model import RobotModel

EFFORT_MARGIN = 0.05  # the share of each effort limit left to the servo's feedback


def reduced_limits(model: RobotModel, margin: float) -> np.ndarray:
    """tau_max (1 - margin) [N m]: the effort the rows give the references; margin in [0, 1)."""
    if not 0.0 <= margin < 1.0:
        from ..errors import ConfigError
        raise ConfigError("torque_rows.margin", margin, "must be in [0, 1)")
    return np.asarray(model.tau_max, dtype=float) * (1.0 - margin)


class TorqueRows:
    """The rows tau_lo - c <= B u <= tau_hi - c (n rows), refilled by :meth:`update`.

    Args:
        model: the observer's robot model (B, C, G and the effort limits tau_max [N m]).
        friction: the observer's FrictionParameters (F).
        residual: the observer's untared residual r (n,) [N m], read at every update (a view).
        margin: the share of tau_max kept free, in [0, 1).

    Attributes (reused arrays): ``A`` (n, n) B(q) [kg m^2]; ``lower``, ``upper`` (n,) [N m]
    the rows' bounds on B u; ``held``: the last motion QP's solution kept the rows.
    """

    def __init__(self, model: RobotModel, friction, residual: np.ndarray, margin: float = EFFORT_MARGIN):
        self.n = n = model.n
        self.model = model
        self.friction = friction
        self.residual = residual
        self.tau_max = reduced_limits(model, margin)
        self.A = np.zeros((n, n))
        self.lower = np.zeros(n)
        self.upper = np.zeros(n)
        self.held = False
        self._c = np.zeros(n)
        self._f = np.zeros(n)
        self._hold = np.zeros(n)
        self._zero = np.zeros(n)
        self._data = model.new_data()

    def update(self, q: np.ndarray, qd: np.ndarray, u_lower: np.ndarray, u_upper: np.ndarray) -> bool:
        """Fill the rows at the references q [rad], qd [rad/s] for the joint bounds (26c)
        u_lower, u_upper [rad/s^2]; False (no rows this cycle) when they are not finite."""
        model, data = self.model, self._data
        cfg = model.configuration(q)
        # c = C qd + G + F - r;  rnea at qdd = 0 gives C qd + G
        c = self._c
        c[:] = pin.rnea(model.pin_model, data, cfg, qd, self._zero)
        c += self.friction.torque(qd, out=self._f)
        c -= self.residual
        self.A[:] = pin.crba(model.pin_model, data, cfg)  # full symmetric (the binding symmetrises)
        np.subtract(self.tau_max, c, out=self.upper)
        np.negative(self.tau_max, out=self.lower)
        self.lower -= c
        # never empty the bounds: hold the torque of u_hold = clip(0, u_inf, u_sup)
        hold = self._hold
        np.clip(0.0, u_lower, u_upper, out=hold)
        np.dot(self.A, hold, out=self._f)
        np.minimum(self.lower, self._f, out=self.lower)
        np.maximum(self.upper, self._f, out=self.upper)
        return bool(np.isfinite(self.upper.sum() + self.lower.sum() + self.A.sum()))


class NativeTorqueRows:
    """:class:`TorqueRows` in the native core (``src/native/torque_rows.cpp``), same arguments
    and attributes; :meth:`attach` hands it to the native motion and redundancy QPs, which then
    fill and keep the rows in C++ (no Python per cycle)."""

    def __init__(self, model: RobotModel, friction, residual: np.ndarray, margin: float = EFFORT_MARGIN):
        from ..robot.native import NativeRobot, load_native
        self.n = model.n
        self.model = model
        self.friction = friction
        self.residual = residual
        self._robot = NativeRobot(model)
        self._core = load_native().TorqueRows(
            self._robot.core, np.asarray(model.tau_max, dtype=float), float(margin),
            np.asarray(friction.viscous, dtype=float), np.asarray(friction.static, dtype=float),
            np.asarray(friction.velocity_eps, dtype=float) * np.ones(model.n), residual)
        self.tau_max = reduced_limits(model, margin)
        self.A = self._core.view_A()
        self.lower = self._core.view_lower()
        self.upper = self._core.view_upper()
        self._attached = ()

    held = property(lambda self: self._core.held, lambda self, v: setattr(self._core, "held", bool(v)))

    def update(self, q: np.ndarray, qd: np.ndarray, u_lower: np.ndarray, u_upper: np.ndarray) -> bool:
        """See TorqueRows.update."""
        return self._core.update(q, qd, u_lower, u_upper)

    def attach(self, motion_qp, q_ref: np.ndarray, redundancy_qp=None) -> None:
        """Add the rows to the native motion QP ``motion_qp`` (NativeMotionQP) at the references'
        position array q_ref [rad] (a view of the native references) and to ``redundancy_qp``."""
        from ..robot.native import load_native
        load_native().attach_torque_rows(motion_qp._core, self._core, q_ref,
                                         None if redundancy_qp is None else redundancy_qp._core)
        self._attached = (motion_qp, q_ref, redundancy_qp)  # keeps q_ref alive with the rows
