"""The motion blocks of the native core (``src/native/joint_bounds.cpp``, ``references.cpp``,
``kinematics.cpp``, ``axis_speed_cap.cpp``, ``task.cpp``): :class:`NativeJointAccelerationBounds`,
:class:`NativeReferenceIntegrator`, :class:`NativeReferenceKinematics`,
:class:`NativeAxisSpeedCap`, :class:`NativeAxisTask` and :func:`native_fill_pose_task` have the
interfaces of the Python blocks (``joint_bounds.py``, ``references.py``, ``kinematics.py``,
``axis_speed_cap.py``, ``task.py``), which stay the specification
(``tests/test_native_joint_bounds.py``, ``test_native_kinematics.py``,
``test_native_axis_speed_cap.py``, ``test_native_task.py``, ``test_native_equivalence.py``). Their arrays are views of the
C++ buffers, updated in place, like the Python blocks' reused arrays.

The obstacle rows (``safety_rows.py``) still read the kinematics' Pinocchio ``data``:
:attr:`NativeReferenceKinematics.data` runs the Python block's Pinocchio pass on it, at the
state of the last update, the first time it is read after each update (no obstacles: never;
an update inside the one-call stage, ``native_stage.py``, is seen from the state it left).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..robot.model import RobotModel
from ..robot.native import NativeRobot, load_native
from .task_target import TaskTarget

_floats = np.ascontiguousarray


def _call(fn, *arrays):
    """fn(*arrays), converting arrays that are not contiguous float64 vectors first."""
    try:
        return fn(*arrays)
    except TypeError:
        return fn(*(np.ascontiguousarray(a, dtype=float) for a in arrays))


class NativeJointAccelerationBounds:
    """Same arguments, attributes and methods as JointAccelerationBounds (eq. 26c)."""

    def __init__(self, q_min, q_max, qd_max, qdd_max, dt: float, position_margin: float = 0.01):
        qd_max = np.asarray(qd_max, dtype=float).reshape(-1)
        n = qd_max.size

        def vec(x):
            return _floats(np.broadcast_to(np.asarray(x, dtype=float), (n,)), dtype=float)

        self.dt = float(dt)
        self._core = core = load_native().JointAccelerationBounds(vec(q_min), vec(q_max), _floats(qd_max),
                                                                  vec(qdd_max), self.dt, float(position_margin))
        for name in ("q_min_inner", "q_max_inner", "q_lo", "q_hi", "qd_max", "qdd_max", "lower", "upper"):
            setattr(self, name, core.view(name))
        self._out = (self.lower, self.upper)

    def reset(self, q: np.ndarray) -> None:
        _call(self._core.reset, q)

    def update(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        _call(self._core.update, q, qd)
        return self._out


class NativeReferenceIntegrator:
    """Same arguments, attributes and methods as ReferenceIntegrator (eqs. 28, 29)."""

    def __init__(self, n: int, dt: float):
        self.dt = float(dt)
        self._core = core = load_native().ReferenceIntegrator(int(n), self.dt)
        self.q = core.view("q")
        self.qd = core.view("qd")
        self.u = core.view("u")

    def reset(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        if qd is None:
            _call(self._core.reset, q)
        else:
            _call(self._core.reset, q, qd)

    def step(self, u: np.ndarray) -> None:
        _call(self._core.step, u)


class NativeReferenceKinematics:
    """Same arguments and attributes as ReferenceKinematics: the TCP pose, J, Jdot, Jdot qd,
    the twist and the capsule end points with their Jacobians at (q, qd)."""

    def __init__(self, model: RobotModel, capsules: bool = True, robot: NativeRobot | None = None):
        self.model = model
        self.pin_model = pm = model.pin_model
        self.tcp = model.tcp_frame_id
        self.robot = robot if robot is not None else NativeRobot(model)
        n = model.n
        local, joint, support = [], [], []
        for pair in (model.capsule_frame_ids if capsules else ()):
            for f in pair:
                frame = pm.frames[f]
                local.append(np.array(frame.placement.translation, dtype=float))
                joint.append(int(frame.parentJoint))
                row = np.zeros(n)
                for j in pm.supports[frame.parentJoint][1:]:
                    row[pm.joints[j].idx_v] = 1.0
                support.append(row)
        E = len(joint)
        self._core = core = load_native().ReferenceKinematics(
            self.robot.core, self.robot.tcp, np.array(local, dtype=float).reshape(E, 3),
            np.array(joint, dtype=np.int32), np.array(support, dtype=float).reshape(E, n))
        for name in ("position", "rotation", "J", "Jdot", "jdot_qd", "twist"):
            setattr(self, name, core.view(name))
        if E:
            self.segments = core.view("segments")
            self.segment_jacobians = core.view("segment_jacobians")
        else:
            self.segments = np.zeros((0, 2, 3))
            self.segment_jacobians = np.zeros((0, 2, 3, n))
        self._q, self._qd = core.view("q"), core.view("qd")
        self._data = model.new_data()
        self._config = np.zeros(model.nq_pinocchio)
        self._data_fresh = False
        self._data_q, self._data_qd = np.full(n, np.nan), np.full(n, np.nan)  # the state of data

    def update(self, q: np.ndarray, qd: np.ndarray) -> None:
        _call(self._core.update, q, qd)
        self._data_fresh = False

    @property
    def data(self) -> pin.Data:
        """Pinocchio's data at the last update (joint Jacobians and their time variation, the
        TCP placement), as the Python block leaves it."""
        if not (self._data_fresh and np.array_equal(self._q, self._data_q)
                and np.array_equal(self._qd, self._data_qd)):
            config = self.model.configuration(self._q, self._config)
            pin.computeJointJacobiansTimeVariation(self.pin_model, self._data, config, self._qd)
            pin.updateFramePlacement(self.pin_model, self._data, self.tcp)
            self._data_q[:] = self._q
            self._data_qd[:] = self._qd
            self._data_fresh = True
        return self._data


class NativeAxisSpeedCap:
    """Same arguments and methods as AxisSpeedCap."""

    def __init__(self, q_min, q_max, qd_max, qdd_max, dt: float = 0.004, braking_time: float = 0.2):
        qd_max = np.asarray(qd_max, dtype=float).reshape(-1)
        n = qd_max.size

        def vec(x):
            return _floats(np.broadcast_to(np.asarray(x, dtype=float), (n,)), dtype=float)

        self.dt = float(dt)
        self.q_min, self.q_max = vec(q_min), vec(q_max)
        self.braking_time = float(braking_time)
        self._core = load_native().AxisSpeedCap(self.q_min, self.q_max, _floats(qd_max), vec(qdd_max), self.dt,
                                                self.braking_time)
        self.reset = self._core.reset

    def update(self, J: np.ndarray, q: np.ndarray, task: TaskTarget, deceleration: float,
               rows_A: np.ndarray | None = None, rows_room: np.ndarray | None = None) -> float:
        if rows_A is None or rows_room is None:
            rows_A = rows_room = None
        args = (J, q, task.gamma, float(task.sigma), float(task.sigma_dot), float(task.sigma_dot_ref),
                float(deceleration), rows_A, rows_room)
        try:
            return self._core.update(*args)
        except TypeError:  # not contiguous float64 arrays
            f = [a if a is None or isinstance(a, float) else np.ascontiguousarray(a, dtype=float) for a in args]
            return self._core.update(*f)


class NativeAxisTask:
    """Same attributes and methods as AxisTask (eq. 26b); fills the Python TaskTarget's arrays."""

    def __init__(self):
        self._core = core = load_native().AxisTask()
        self.p0 = core.view("p0")
        self.R0 = core.view("R0")

    axis = property(lambda self: self._core.axis)
    rotational = property(lambda self: self._core.rotational)
    active = property(lambda self: self._core.active)

    def start(self, p0: np.ndarray, R0: np.ndarray, axis: int, rotational: bool) -> None:
        _call(lambda p, R: self._core.start(p, R, int(axis), bool(rotational)), p0, R0)

    def hold(self, p: np.ndarray, R: np.ndarray) -> None:
        _call(self._core.hold, p, R)

    def fill(self, kin, target: TaskTarget, sigma: float, sigma_dot: float, sigma_ref: float,
             sigma_dot_ref: float) -> TaskTarget:
        core = self._core
        core.fill(kin.position, kin.rotation, kin.twist, target.gamma, target.error, target.error_dot,
                  target.feedforward, float(sigma), float(sigma_dot))
        if core.active:
            target.rotational = core.rotational
            target.sigma = sigma
            target.sigma_dot = sigma_dot
            target.sigma_ref = sigma_ref
            target.sigma_dot_ref = sigma_dot_ref
        else:
            target.rotational = False
            target.sigma = target.sigma_dot = target.sigma_ref = target.sigma_dot_ref = 0.0
        return target


def native_fill_pose_task(kin, target: TaskTarget, p_ref: np.ndarray, R_ref: np.ndarray,
                          twist_ref: np.ndarray, accel_ref: np.ndarray) -> TaskTarget:
    """fill_pose_task (plain mode) in the native core."""
    _call(lambda p, R, w, a: load_native().fill_pose_task(kin.position, kin.rotation, kin.twist, target.gamma,
                                                          target.error, target.error_dot, target.feedforward,
                                                          p, R, w, a), p_ref, R_ref, twist_ref, accel_ref)
    target.rotational = False
    target.sigma = target.sigma_dot = target.sigma_ref = target.sigma_dot_ref = 0.0
    return target
