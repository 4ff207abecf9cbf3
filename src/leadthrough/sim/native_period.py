"""The compiled plant period: the servo and MuJoCo steps of one control period in one call.

:meth:`SimRobot.write`'s loop over the plant steps of a period (:meth:`SimRobot._steps`:
``Plant.step`` with the servo of :class:`~leadthrough.sim.servo.JointServo`, the pushes of
``Plant.set_wrench``) is the specification; ``leadthrough._native.PlantPeriod`` computes the
same bits (tests/test_plant_period.py) without a Python call per step, and the true TCP pose
and twist that :meth:`SimRobot.read` takes (``Plant.tcp_pose_into``, ``tcp_twist_into``). It
works on the Python objects' own buffers, by address (mjModel and mjData, the servo's and the
plant's arrays), and calls MuJoCo's functions and the BLAS ``dgemv`` that numpy's ``dot``
calls, from the libraries already loaded. :func:`plant_period` returns None where it does
not apply (no compiled core, another MuJoCo than the one it was built for, no numpy wheel's
OpenBLAS, an operator other than the scripted one), and the Python code runs.
"""

from __future__ import annotations

import ctypes
import glob
import os
from functools import lru_cache

import mujoco
import numpy as np

from .hand import ScriptedOperator


@lru_cache(maxsize=1)
def _functions() -> tuple[int, ...] | None:
    """Addresses of mj_step, mj_applyFT, numpy's cblas_dgemv and dgesv, mj_kinematics,
    mj_comPos, mj_comVel, mj_objectVelocity, and the thread-local and global log handler
    functions that mujoco's own bindings catch MuJoCo's errors with, or None."""
    libs = os.path.join(os.path.dirname(os.path.dirname(np.__file__)), "numpy.libs")
    blas = glob.glob(os.path.join(libs, "libscipy_openblas64_*.so"))
    mj = glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "libmujoco.so*"))
    if len(blas) != 1 or not mj:
        return None
    try:
        blas_lib = ctypes.CDLL(blas[0], mode=os.RTLD_NOLOAD | os.RTLD_LAZY)  # numpy's, already loaded
        mj_lib = ctypes.CDLL(sorted(mj)[0], mode=os.RTLD_NOLOAD | os.RTLD_LAZY)
        functions = (mj_lib.mj_step, mj_lib.mj_applyFT, blas_lib.scipy_cblas_dgemv64_, blas_lib.scipy_dgesv_64_,
                     mj_lib.mj_kinematics,
                     mj_lib.mj_comPos, mj_lib.mj_comVel, mj_lib.mj_objectVelocity,
                     mj_lib._mjPRIVATE_setTlsLogHandler, mj_lib._mjPRIVATE_getGlobalLogHandler)
    except (OSError, AttributeError):
        return None
    return tuple(ctypes.cast(f, ctypes.c_void_p).value for f in functions)


def _native_class():
    try:
        from .. import _native
    except ImportError:
        return None
    cls = getattr(_native, "PlantPeriod", None)
    if cls is None or getattr(_native, "MUJOCO_HEADER_VERSION", None) != mujoco.mj_version():
        return None
    return cls


def _address(a: np.ndarray) -> int:
    """The data address of a C-contiguous array (ValueError otherwise)."""
    if not a.flags.c_contiguous:
        raise ValueError(f"an array handed to the plant period must be C-contiguous, got strides {a.strides}")
    return a.__array_interface__["data"][0]


class NativePeriod:
    """One SimRobot's compiled period: ``run()`` does what the Python loop of
    :meth:`SimRobot.write` does after the references are set, and returns the number of steps
    that ended in contact and whether every |q|, |qd|, |qdd| is within the bounds of
    :meth:`SimRobot._check_stability`'s quick pass; ``applies()`` says whether it may run this
    period."""

    def __init__(self, cls, functions, robot):
        plant, servo = robot.plant, robot.plant.servo
        self.robot, self.plant, self.servo = robot, plant, servo
        steps = robot.substeps
        n = plant.n
        m = plant.mj_model
        self._wrenches = np.zeros((steps, 6))
        obstacle = np.zeros(m.ngeom, dtype=np.uint8)
        obstacle[plant._obstacle_geoms] = 1
        sample = plant._sample
        noisy = plant._noisy
        # owners of every buffer handed over by address (kept alive as long as this object)
        self._keep = [servo._table, servo._lag_column, servo.q_ref, servo.qd_ref, servo.qdd_ref,
                      servo._qd_lo, servo._qd_hi, servo._tau_lo, servo._tau_hi,
                      plant._qpos_view, plant._qvel_view, plant._ctrl_view, plant._applied_view,
                      plant._tau_cmd, sample.tau_ext_true, plant._wrench, plant._joint_torque,
                      sample.q if noisy else plant._tau_cmd, sample.qd if noisy else plant._tau_cmd,
                      sample.tau if noisy else plant._tau_cmd, obstacle, plant._qacc_view, robot._state_bound]
        buffers = [_address(a) for a in self._keep]
        # the servo's two integral rows, used in turn (JointServo.torque)
        self._integrals = {id(b[2]): _address(b[2]) for b in servo._buffers}
        self._period = cls(m._address, plant.mj_data._address, n, steps, int(plant.tcp_body), noisy,
                           bool(plant._has_obstacles), buffers,
                           (float(servo._kp[0]), float(servo._gains[0, 0]), float(servo._gains[1, 0]),
                            servo.ki / servo.kv * servo.dt),
                           list(functions))
        # each period computes its references from the lag (the same bits as the table's,
        # tests/test_sim_speed.py), here and in the Python loop should a period fall back to it
        servo.tabulate = False
        self._steps = steps
        self._no_noise = np.zeros((steps, 3, n))
        self._no_noise_row = _address(self._no_noise)
        self._wrench_rows = _address(self._wrenches)
        # reset patterns: the push is set anew before the first m steps (m = 1..steps: while it ramps)
        self._patterns = np.tril(np.ones((steps, steps), dtype=np.uint8))
        self._pattern_rows = [_address(self._patterns[m]) for m in range(steps)]
        # the servo's B and feed-forward of the period, copied (an array's address costs more)
        self._B, self._tau_ff = np.zeros((n, n)), np.zeros(n)
        self._B_row, self._tau_ff_row = _address(self._B), _address(self._tau_ff)
        self._noise_of = (None, 0)  # (the plant's noise block, its address)
        truth = robot.truth
        self._truth = (truth.tcp_position, truth.tcp_rotation, truth.tcp_twist)
        self._truth_rows = tuple(_address(a) for a in self._truth)
        self._hand = robot.hand

    def run(self) -> tuple[int, bool]:
        robot, plant, servo, hand = self.robot, self.plant, self.servo, self.robot.hand
        wrenches, tcp = self._wrenches, robot._tcp
        # the pushes of the steps, evaluated where the Python loop evaluates them: at the first
        # step, and at the following ones while the push ramps
        t = plant.mj_data.time
        dt = plant.mj_model.opt.timestep
        # (read() evaluated the hand at this time and TCP already: the same call again is the same)
        wrenches[0] = hand.wrench if robot._hand_time == t else hand.at(t, tcp)
        evaluated = 1
        while evaluated < self._steps and hand.ramping:
            t = t + dt
            wrenches[evaluated] = hand.at(t, tcp)
            evaluated += 1
        self._B[:] = servo.B_ref
        self._tau_ff[:] = servo.tau_ff
        noise = 0
        if plant._noisy:
            block, noise = self._noise_of
            if block is not plant._noise:
                block = plant._noise
                noise = _address(block)
                self._noise_of = (block, noise)
            noise += plant._noise_index * block.strides[0]
        else:
            noise = self._no_noise_row
        contact_steps, last_contacts, nxt, pushing, state_ok = self._period.run(
            self._wrench_rows, self._pattern_rows[evaluated - 1], self._B_row, self._tau_ff_row,
            self._integrals[id(servo.integral)], servo.t_ref, len(servo._lags), noise, plant._disturbed)
        servo._next = nxt
        plant._pushing = pushing
        if plant._noisy:
            plant._noise_index += self._steps
        sample = plant._sample
        sample.t = plant.mj_data.time
        sample.contacts = last_contacts
        return contact_steps, state_ok

    def tcp_state(self) -> None:
        """The true TCP pose and twist into the robot's truth, as Plant.tcp_pose_into and
        Plant.tcp_twist_into compute them."""
        plant = self.plant
        plant._synced_time = self._period.tcp_state(plant._synced_time, *self._truth_rows)

    def reads_truth(self) -> bool:
        """tcp_state may fill the robot's truth (its arrays are the ones handed over)."""
        truth = self.robot.truth
        return (truth.tcp_position is self._truth[0] and truth.tcp_rotation is self._truth[1]
                and truth.tcp_twist is self._truth[2])

    def applies(self) -> bool:
        """The period can run compiled: the noise block holds its steps, the servo's B is
        C-ordered, no step is marked to skip its measurement already, nobody replaced the
        plant's step, the hand or the servo's buffers."""
        plant, servo = self.plant, self.servo
        if (plant._skip_measurement or "step" in plant.__dict__ or self.robot.hand is not self._hand
                or servo._table is not self._keep[0] or id(servo.integral) not in self._integrals):
            return False
        if plant._noisy and plant._noise_index + self._steps > plant._noise.shape[0]:
            return False
        # (numpy's dot calls the column-major dgemv on another layout; pin.crba's B is C-ordered)
        return servo.B_ref.flags.c_contiguous


def plant_period(robot) -> NativePeriod | None:
    """The compiled period of ``robot`` (a SimRobot), or None where it does not apply."""
    cls = _native_class()
    functions = _functions()
    if (cls is None or functions is None or os.environ.get("LEADTHROUGH_PYTHON_PLANT")
            or not isinstance(robot.hand, ScriptedOperator)):  # (its pushes depend on t alone)
        return None
    return NativePeriod(cls, functions, robot)
