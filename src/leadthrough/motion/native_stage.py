"""The motion stage in one native call (``src/native/stage.cpp``, issue 15): the twin of
:meth:`MotionStage.step <leadthrough.motion.stage.MotionStage.step>` and ``solve``
(``motion/stage.py`` stays the specification; ``tests/test_native_stage.py`` holds them
together), composing the C++ blocks the stage's native adapters already own, so
``reset``, ``resync``, the warm starts and the rest posture set through them act on it too.

* :class:`NativeTaskTarget`: a :class:`TaskTarget` whose arrays and scalars are the native
  stage's buffer, so the target reaches C++ with no per-field work; any other TaskTarget is
  passed as its arrays and scalars (one call still).
* :class:`NativeMotionResult`: a :class:`MotionResult` reading the C++ result (``u`` and
  ``timing`` are views, the scalars properties).
* :class:`NativeStage`: the binding of one :class:`MotionStage`'s blocks.
"""

from __future__ import annotations

import numpy as np

from ..robot.native import load_native
from .stage import MotionResult, MotionStatus
from .task_target import TaskTarget

_STATUS = tuple(MotionStatus)


def _scalar(i: int, kind=float):
    def get(self):
        return kind(self._s[i])

    def put(self, value):
        self._s[i] = value

    return property(get, put)


def _array(i: int, name: str):
    def get(self):
        return self._arrays[i]

    def put(self, value):  # in-place operators (a -= b) assign the same array back
        if value is not self._arrays[i]:
            raise AttributeError(f"NativeTaskTarget.{name} is the native buffer: write into it "
                                 f"({name}[:] = ...), it cannot be replaced")

    return property(get, put)


class NativeTaskTarget(TaskTarget):
    """A TaskTarget over the native stage's TaskBuffer (``stage.hpp``): gamma, error,
    error_dot [m, rad, m/s, rad/s] and feedforward [m/s^2, rad/s^2] (6,) are views written in
    place as for any TaskTarget; rotational, sigma [m or rad], sigma_dot [m/s or rad/s],
    sigma_ref, sigma_dot_ref read and write the buffer's scalars. The arrays cannot be
    replaced (the call would not see a new one): ``target.gamma = x`` raises AttributeError
    (``target.gamma += x``, in place, is fine)."""

    def __init__(self, core):
        self._core = core
        self._arrays = tuple(core.view(name) for name in ("gamma", "error", "error_dot", "feedforward"))
        self._s = core.view("scalars")

    gamma = _array(0, "gamma")
    error = _array(1, "error")
    error_dot = _array(2, "error_dot")
    feedforward = _array(3, "feedforward")

    rotational = _scalar(0, bool)
    sigma = _scalar(1)
    sigma_dot = _scalar(2)
    sigma_ref = _scalar(3)
    sigma_dot_ref = _scalar(4)


def _result(name: str, kind=float):
    return property(lambda self: kind(getattr(self._core, name)))


class NativeMotionResult(MotionResult):
    """The native stage's MotionResult: u [rad/s^2] (n,) and timing [s] (4,) are views of the
    C++ result, updated in place every cycle; the other fields read it (see MotionResult)."""

    def __init__(self, core):
        self._core = core
        self.u = core.view("u")
        self.timing = core.view("timing")

    status = property(lambda self: _STATUS[self._core.status])
    task_acceleration = _result("task_acceleration")
    slack = _result("slack")
    redundancy_ok = _result("redundancy_ok", bool)
    rows_ok = _result("rows_ok", bool)
    min_distance = _result("min_distance")
    motion_time = _result("motion_time")
    redundancy_time = _result("redundancy_time")


class NativeStage:
    """The native motion stage over the blocks of ``stage`` (a MotionStage with the native
    back end and DAQP): :attr:`target`, :attr:`result`, :meth:`step`, :meth:`step_with` and
    :meth:`solve`."""

    def __init__(self, stage):
        safety = stage.safety._core if stage.safety is not None else None
        redundancy = stage.redundancy._core if stage.redundancy is not None else None
        c = stage.config
        self._core = core = load_native().MotionStage(
            stage.kin._core, safety, stage.bounds._core, stage.cap._core, stage.qp._core, stage.relaxed._core,
            stage.braking._core, redundancy, stage.references._core, float(c.task_acceleration),
            float(c.task_angular_acceleration))
        self.target = NativeTaskTarget(core)
        self.result = NativeMotionResult(core)
        self.step = core.step  # one cycle for :attr:`target`
        self._step_with = core.step_with
        self._solve = core.solve

    def step_with(self, target: TaskTarget) -> MotionResult:
        """One cycle for a TaskTarget that is not :attr:`target` (its arrays are read in C++)."""
        try:
            self._step_with(target.gamma, target.error, target.error_dot, target.feedforward,
                            bool(target.rotational), target.sigma, target.sigma_dot, target.sigma_ref,
                            target.sigma_dot_ref)
        except TypeError:  # arrays that are not contiguous float64 (6,)
            self._step_with(*(np.ascontiguousarray(a, dtype=float) for a in
                              (target.gamma, target.error, target.error_dot, target.feedforward)),
                            bool(target.rotational), float(target.sigma), float(target.sigma_dot),
                            float(target.sigma_ref), float(target.sigma_dot_ref))
        return self.result

    def solve(self, u_lower, u_upper, target: TaskTarget, obstacle_A, obstacle_b, obstacle_room=None,
              obstacle_depth=None) -> MotionResult:
        """MotionStage.solve in one native call (same arguments; units there)."""
        f = np.ascontiguousarray
        arrays = (f(u_lower, dtype=float), f(u_upper, dtype=float),
                  *(f(a, dtype=float) for a in (target.gamma, target.error, target.error_dot, target.feedforward)))
        rows = tuple(None if a is None else f(a, dtype=float)
                     for a in (obstacle_A, obstacle_b, obstacle_room, obstacle_depth))
        self._solve(*arrays, bool(target.rotational), float(target.sigma), float(target.sigma_dot),
                    float(target.sigma_ref), float(target.sigma_dot_ref), *rows)
        return self.result


__all__ = ["NativeMotionResult", "NativeStage", "NativeTaskTarget"]
