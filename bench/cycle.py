"""Benchmark 1: cycle time of ``LeadThroughController.step`` on the Panda near three boxes.

The session runs through the package's one :class:`~leadthrough.loop.ControlLoop` on the
:class:`~leadthrough.sim.ideal_robot.IdealRobot` (no physics engine), so 10^5 cycles take
little more than the controller's own time: the measured q, qd of cycle k+1 are the
references commanded at cycle k, and the measured motor torque is synthesised from the
controller's own model so that the momentum observer sees exactly the operator's push
(``tau = RNEA(q, qd, u_prev) + F(qd) - J(q)^T w``);

* the operator is a goal-seeking hand: a list of targets, each an offset of the TCP along
  (or a rotation about) one base axis from the start pose; during a segment the hand pushes
  along that axis with ``clip(K * error, +-F_max)`` plus 20 % cross-talk on the other two
  axes (so voting has something to reject), then lets go for a while (enabled, no push);
  once per round the enabling device is released. Some targets lie behind an obstacle, so
  the obstacle rows bind; each axis ends with a target at the start pose, so the arm does
  not drift away over 10^5 cycles.

Three boxes stand near the arm (beside the forearm, beside the hand, a table under the
tool), all within the rows' activation distance (~0.25 m) of some link at the start pose.

Timing: ``Command.cycle_time`` (measured inside ``step``) and ``Command.timing`` (per block,
names in ``leadthrough.controller.BLOCKS``) of every cycle, plus the wall time of the
``step`` call seen from outside. The synthesis of the next measurement is outside all of them.
"""

from __future__ import annotations

import cProfile
import gc
import io
import pstats
import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from leadthrough.controller import BLOCKS, ControllerConfig, LeadThroughController
from leadthrough.guidance.state_machine import State
from leadthrough.loop import ControlLoop, LoopObserver, SimulatedClock
from leadthrough.motion.config import SafetyConfig
from leadthrough.motion.obstacles import BoxObstacle
from leadthrough.robot import RobotModel
from leadthrough.sim.ideal_robot import IdealRobot
from leadthrough.io.robot_files import load_robot

RATE_HZ = 250.0
WARMUP_CYCLES = 500  # 2 s: lazy set-up, caches, first QPs; excluded from the statistics

# (center [m], size [m]) in the Panda's base frame; the Panda's home pose has the TCP at
# (0.46, 0, 0.40), the forearm (link 5) at y ~ 0..0.1, z ~ 0.6, the hand at y -0.04..0.08.
BOXES = (
    ((0.25, -0.26, 0.62), (0.20, 0.10, 0.30)),  # beside the forearm, -Y (like Exp. 3's box)
    ((0.50, 0.30, 0.45), (0.15, 0.10, 0.30)),   # beside the hand, +Y
    ((0.50, 0.00, 0.14), (0.40, 0.50, 0.08)),   # a table under the tool
)

# (kind, axis, offset): "t" translation offset [m] or "r" rotation [rad] from the start pose
TARGETS = (
    ("t", 0, 0.12), ("t", 0, -0.10), ("t", 0, 0.0),
    ("t", 1, 0.15), ("t", 1, -0.15), ("t", 1, 0.0),   # both sides are blocked by a box
    ("t", 2, -0.25), ("t", 2, 0.10), ("t", 2, 0.0),   # downwards the table stops the hand
    ("r", 0, 0.40), ("r", 0, -0.40), ("r", 0, 0.0),
    ("r", 2, 0.50), ("r", 2, -0.50), ("r", 2, 0.0),
)
PUSH_TIME = 2.0      # [s] per target
LET_GO_TIME = 0.5    # [s] enabled, no push, after each target
RELEASE_TIME = 0.5   # [s] enabling device released, once per round
FORCE_GAIN, FORCE_MAX = 150.0, 15.0    # [N/m], [N]
TORQUE_GAIN, TORQUE_MAX = 4.0, 1.5     # [N m/rad], [N m]
CROSS_TALK = 0.2


def boxes() -> list[BoxObstacle]:
    return [BoxObstacle(center, size) for center, size in BOXES]


class GoalOperator:
    """The scripted hand of the module docstring; ``at(t, position)`` -> wrench (the TCP's
    rotation comes from ``truth``, the robot's)."""

    def __init__(self, position0: np.ndarray, rotation0: np.ndarray, truth=None):
        self.p0 = np.array(position0, dtype=float)
        self.R0 = np.array(rotation0, dtype=float)
        self.truth = truth
        self.wrench = np.zeros(6)
        self.segment = PUSH_TIME + LET_GO_TIME
        self.round = len(TARGETS) * self.segment + RELEASE_TIME
        self.enable = True
        self.orientation = False
        self._signs = np.array([1.0, -1.0, 1.0])
        self._rot_targets = [pin.exp3(offset * np.eye(3)[axis]) @ self.R0 if kind == "r" else None
                             for kind, axis, offset in TARGETS]

    def reset(self) -> None:
        self.enable, self.orientation = True, False

    def at(self, t: float, position: np.ndarray, rotation: np.ndarray | None = None) -> np.ndarray:
        rotation = self.truth.tcp_rotation if rotation is None else rotation
        w = self.wrench
        w[:] = 0.0
        tr = t % self.round
        index = int(tr // self.segment)
        if index >= len(TARGETS):  # enabling device released
            self.enable = False
            return w
        self.enable = True
        kind, axis, offset = TARGETS[index]
        self.orientation = kind == "r"
        if tr - index * self.segment >= PUSH_TIME:
            return w  # let go
        if kind == "t":
            error = self.p0[axis] + offset - position[axis]
            main = float(np.clip(FORCE_GAIN * error, -FORCE_MAX, FORCE_MAX))
            part = w[:3]
        else:
            error = float(pin.log3(self._rot_targets[index] @ rotation.T)[axis])
            main = float(np.clip(TORQUE_GAIN * error, -TORQUE_MAX, TORQUE_MAX))
            part = w[3:]
        part[:] = CROSS_TALK * abs(main) * self._signs
        part[axis] = main
        return w


@dataclass
class CycleRun:
    cycle_time: np.ndarray      # [s] (N,) Command.cycle_time
    call_time: np.ndarray       # [s] (N,) wall time of the step() call, from outside
    cpu_time: np.ndarray        # [s] (N,) thread CPU time of the step() call (immune to preemption)
    block_time: np.ndarray      # [s] (N, len(BLOCKS)) Command.timing
    rows: np.ndarray            # (N,) obstacle rows handed to the QPs
    state: np.ndarray           # (N,) state machine state
    status: np.ndarray          # (N,) motion status, 3: sample held
    min_distance: np.ndarray    # [m] (N,) smallest link-obstacle distance the controller computed
    wall: float                 # [s] the whole measured loop, synthesis included
    gc_collections: int         # garbage collections during the measured cycles (all generations)


def make_controller(model: RobotModel, link_geometry: str | None = None,
                    backend: str = "python") -> LeadThroughController:
    """Defaults: damper rows on the links' convex geometry, DAQP, v_max 0.25 m/s;
    ``link_geometry`` = "capsules" for the capsules; ``backend`` "python" or "native" (issue 15)."""
    config = ControllerConfig(rate_hz=RATE_HZ, safety=SafetyConfig(link_geometry=link_geometry), backend=backend)
    return LeadThroughController(model, config, friction="nominal", obstacles=boxes())


class _TimedController:
    """The controller as the loop sees it, with the step call timed from outside (wall and
    thread CPU time) and, optionally, profiled."""

    def __init__(self, controller: LeadThroughController, profile: cProfile.Profile | None):
        self.controller = controller
        self.command = controller.command
        self.profile = profile
        self.call_time = self.cpu_time = 0.0

    def reset(self, q, t=0.0):
        self.controller.reset(q, t=t)

    def account_compute_time(self, t, seconds):
        self.controller.account_compute_time(t, seconds)

    def pop_events(self):
        return self.controller.pop_events() if self.controller.cycle % 250 == 0 else []

    def step(self, m):
        if self.profile is not None:
            self.profile.enable()
        c0 = time.thread_time()
        t0 = time.perf_counter()
        cmd = self.controller.step(m)
        t1 = time.perf_counter()
        c1 = time.thread_time()
        if self.profile is not None:
            self.profile.disable()
        self.call_time, self.cpu_time = t1 - t0, c1 - c0
        return cmd


class _Recorder(LoopObserver):
    def __init__(self, timed: _TimedController, out: "CycleRun", progress):
        self.timed, self.out, self.progress = timed, out, progress
        self.total = WARMUP_CYCLES + out.cycle_time.size
        self.wall0 = 0.0
        self.gc_before = 0

    def on_cycle(self, loop, record) -> None:
        k = record.k
        if k == WARMUP_CYCLES - 1:
            self.gc_before = sum(s["collections"] for s in gc.get_stats())
            self.wall0 = time.perf_counter()
        i = k - WARMUP_CYCLES
        if i >= 0:
            cmd, out = record.command, self.out
            out.cycle_time[i] = cmd.cycle_time
            out.call_time[i] = self.timed.call_time
            out.cpu_time[i] = self.timed.cpu_time
            out.block_time[i] = cmd.timing
            out.rows[i] = self.timed.controller.motion.safety.rows.count
            out.state[i] = int(cmd.state)
            out.status[i] = int(cmd.motion_status) if cmd.safety != 1 else 3
            out.min_distance[i] = cmd.min_distance
        if k % 250 == 0 and self.progress is not None:
            self.progress(min(250, self.total - k))

    def on_stop(self, loop, result) -> None:
        self.out.wall = time.perf_counter() - self.wall0
        self.out.gc_collections = sum(s["collections"] for s in gc.get_stats()) - self.gc_before


REALTIME_PRIORITY = 80  # SCHED_FIFO priority of a real-time run (libfranka's loop: 80 as well)


class realtime_scheduling:
    """SCHED_FIFO at REALTIME_PRIORITY and the process's memory locked (mlockall), as a robot's
    control thread runs (libfranka's RealtimeConfig::kEnforce); restored on exit. ``active``
    says whether the system allowed it (root or CAP_SYS_NICE; else nothing changes)."""

    def __enter__(self):
        import ctypes
        import os

        self.active, self.locked = False, False
        self._policy = os.sched_getscheduler(0)
        self._param = os.sched_getparam(0)
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(REALTIME_PRIORITY))
            self.active = True
        except (PermissionError, OSError):
            return self
        libc = ctypes.CDLL(None, use_errno=True)
        self.locked = libc.mlockall(3) == 0  # MCL_CURRENT | MCL_FUTURE
        return self

    def __exit__(self, *exc):
        import ctypes
        import os

        if self.locked:
            ctypes.CDLL(None).munlockall()
        if self.active:
            os.sched_setscheduler(0, self._policy, self._param)


def run(cycles: int, *, gc_enabled: bool = True, model: RobotModel | None = None,
        profile: cProfile.Profile | None = None, progress=None, instrument=None,
        link_geometry: str | None = None, backend: str = "python") -> CycleRun:
    """Reset at the home pose, WARMUP_CYCLES unrecorded, then ``cycles`` recorded cycles.
    ``profile``: a cProfile.Profile enabled around each ``step`` call only.
    ``instrument(controller)``: called once the controller is built (see function_times).
    ``link_geometry``: the obstacle rows' link geometry (None: the default, convex).
    ``backend``: the controller's back end ("python" or "native"). Run it inside
    ``realtime_scheduling()`` for a real-time thread's figures."""
    model = model or load_robot("panda")
    ctl = make_controller(model, link_geometry, backend)
    if instrument is not None:
        instrument(ctl)
    q = np.array(model.home, dtype=float)
    start = model.tcp_pose(q)
    robot = IdealRobot(model, rate_hz=RATE_HZ, q0=q)
    robot.hand = GoalOperator(start.position, start.rotation, robot.truth)
    out = CycleRun(np.zeros(cycles), np.zeros(cycles), np.zeros(cycles), np.zeros((cycles, len(BLOCKS))),
                   np.zeros(cycles, dtype=np.int32), np.zeros(cycles, dtype=np.int8),
                   np.zeros(cycles, dtype=np.int8), np.zeros(cycles), 0.0, 0)
    timed = _TimedController(ctl, profile)
    was_enabled = gc.isenabled()
    gc.collect()
    if gc_enabled:
        gc.enable()
    else:
        gc.disable()
    try:
        ControlLoop(robot, timed, SimulatedClock(), [_Recorder(timed, out, progress)]).run(WARMUP_CYCLES + cycles)
    finally:
        if was_enabled:
            gc.enable()
        else:
            gc.disable()
    return out


def _us(x) -> float:
    return round(float(x) * 1e6, 2)


def summarize(run_: CycleRun) -> dict:
    ct = run_.cycle_time
    n = ct.size
    axis_states = (run_.state >= int(State.TRANSLATE_X)).mean()
    stats = {
        "cycles": int(n),
        "median_us": _us(np.median(ct)),
        "p90_us": _us(np.percentile(ct, 90)),
        "p99_us": _us(np.percentile(ct, 99)),
        "p99.9_us": _us(np.percentile(ct, 99.9)),
        "max_us": _us(ct.max()),
        "mean_us": _us(ct.mean()),
        "over_250us": int((ct > 250e-6).sum()),
        "over_1ms": int((ct > 1e-3).sum()),
        "over_4ms_deadline": int((ct > 4e-3).sum()),
        "call_median_us": _us(np.median(run_.call_time)),
        "call_max_us": _us(run_.call_time.max()),
        # what the code costs when it has the CPU: thread CPU time of the step() call
        "cpu_median_us": _us(np.median(run_.cpu_time)),
        "cpu_p99_us": _us(np.percentile(run_.cpu_time, 99)),
        "cpu_p99.9_us": _us(np.percentile(run_.cpu_time, 99.9)),
        "cpu_max_us": _us(run_.cpu_time.max()),
        # cycles whose wall time exceeds their CPU time by > 100 us: the thread was not running
        "preempted_cycles": int((run_.call_time - run_.cpu_time > 100e-6).sum()),
        "preempted_wall_share": round(float(np.clip(run_.call_time - run_.cpu_time, 0.0, None).sum()
                                            / run_.call_time.sum()), 4),
        "block_median_us": {name: _us(np.median(run_.block_time[:, j])) for j, name in enumerate(BLOCKS)},
        "block_p99_us": {name: _us(np.percentile(run_.block_time[:, j], 99)) for j, name in enumerate(BLOCKS)},
        "block_max_us": {name: _us(run_.block_time[:, j].max()) for j, name in enumerate(BLOCKS)},
        "fraction_cycles_with_obstacle_rows": round(float((run_.rows > 0).mean()), 4),
        "obstacle_rows_median_when_active": (int(np.median(run_.rows[run_.rows > 0]))
                                             if (run_.rows > 0).any() else 0),
        "obstacle_rows_max": int(run_.rows.max()),
        "fraction_cycles_in_axis_state": round(float(axis_states), 4),
        "fraction_cycles_disabled": round(float((run_.state == int(State.DISABLED)).mean()), 4),
        "status_counts": {name: int((run_.status == code).sum())
                          for code, name in ((0, "ok"), (1, "relaxed"), (2, "braking"), (3, "hold"))},
        "min_distance_m": round(float(np.min(run_.min_distance)), 5),
        "loop_wall_s": round(run_.wall, 3),
        "gc_collections": run_.gc_collections,
    }
    # the worst cycles: which block took the time
    worst = np.argsort(ct)[-5:][::-1]
    stats["worst_cycles"] = [{"index": int(i), "cycle_us": _us(ct[i]), "cpu_us": _us(run_.cpu_time[i]),
                              "status": int(run_.status[i]), "state": int(run_.state[i]),
                              "blocks_us": {name: _us(run_.block_time[i, j]) for j, name in enumerate(BLOCKS)}}
                             for i in worst]
    # the worst cycles by CPU time: the code's own tail, preemption excluded
    worst_cpu = np.argsort(run_.cpu_time)[-5:][::-1]
    stats["worst_cpu_cycles"] = [{"index": int(i), "cycle_us": _us(ct[i]), "cpu_us": _us(run_.cpu_time[i]),
                                  "status": int(run_.status[i]), "state": int(run_.state[i]),
                                  "rows": int(run_.rows[i]),
                                  "blocks_us": {name: _us(run_.block_time[i, j]) for j, name in enumerate(BLOCKS)}}
                                 for i in worst_cpu]
    # CPU time by QP status (relaxed / braking cycles solve more QPs)
    stats["cpu_median_us_by_status"] = {name: _us(np.median(run_.cpu_time[run_.status == code]))
                                        for code, name in ((0, "ok"), (1, "relaxed"), (2, "braking"), (3, "hold"))
                                        if (run_.status == code).any()}
    return stats


def profile_text(prof: cProfile.Profile, top: int = 30) -> str:
    stream = io.StringIO()
    ps = pstats.Stats(prof, stream=stream)
    ps.sort_stats("tottime").print_stats(top)
    stream.write("\n\n---- same profile, top %d by cumulative time ----\n" % top)
    ps.sort_stats("cumulative").print_stats(top)
    return stream.getvalue()


def kernel_costs(model: RobotModel, repeats: int = 2000) -> dict:
    """Median cost [us] of the compiled calls one cycle makes, at a mid-session state of the
    benchmark (for splitting the cycle into compiled work and Python overhead)."""
    from scipy.linalg import lapack

    ctl = make_controller(model)
    q = np.array(model.home, dtype=float)
    ctl.reset(q)
    qd = np.full(model.n, 0.05)
    pm = model.pin_model
    data = pm.createData()
    perf = time.perf_counter

    def med(fn) -> float:
        fn()
        ts = np.empty(repeats)
        for i in range(repeats):
            t0 = perf()
            fn()
            ts[i] = perf() - t0
        return _us(np.median(ts))

    tcp = model.tcp_frame_id
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    J = pin.computeFrameJacobian(pm, data, q, tcp, lwa)
    out = {
        "pin.crba": med(lambda: pin.crba(pm, data, q)),
        "pin.computeCoriolisMatrix": med(lambda: pin.computeCoriolisMatrix(pm, data, q, qd)),
        "pin.computeGeneralizedGravity": med(lambda: pin.computeGeneralizedGravity(pm, data, q)),
        "pin.computeFrameJacobian": med(lambda: pin.computeFrameJacobian(pm, data, q, tcp, lwa)),
        "J @ J.T + lapack.dsyev (6x6)": med(lambda: lapack.dsyev(J @ J.T)),
        "pin.computeJointJacobiansTimeVariation": med(
            lambda: pin.computeJointJacobiansTimeVariation(pm, data, q, qd)),
        "pin.computeJointJacobians+updateFramePlacements": med(
            lambda: (pin.computeJointJacobians(pm, data, q), pin.updateFramePlacements(pm, data))),
        "pin.getFrameJacobian": med(lambda: pin.getFrameJacobian(pm, data, tcp, lwa)),
        "pin.rnea (not in the cycle: the bench's torque synthesis)": med(
            lambda: pin.rnea(pm, data, q, qd, qd)),
    }
    query = ctl.motion.safety.query
    sdata = ctl.motion.safety._data
    pin.computeJointJacobians(pm, sdata, q)
    pin.updateFramePlacements(pm, sdata)
    out["pin.updateGeometryPlacements"] = med(
        lambda: pin.updateGeometryPlacements(pm, sdata, query.geometry_model, query.geometry_data))
    gm, gd = query.geometry_model, query.geometry_data
    out["pin.computeDistance (one capsule-box pair, coal GJK)"] = med(lambda: pin.computeDistance(gm, gd, 0))
    out["DistanceQuery.compute_from_kinematics (all pairs, Python loop incl.)"] = med(
        lambda: query.compute_from_kinematics(sdata))
    out["SafetyConstraints.update (whole block)"] = med(lambda: ctl.motion.safety.update(q, qd))
    return out


# -- a profile in which compiled calls are visible ---------------------------------------------
#
# cProfile records calls of Python functions and of builtin_function_or_method objects only:
# Boost.Python functions (pinocchio, coal), Cython functions (daqp), f2py objects (LAPACK),
# numpy ufuncs and numpy's C-implemented dispatchers (np.dot, np.copyto, ...) are invisible
# to it, so their time lands in the *calling* Python function's tottime. For the split
# "Python overhead vs pinocchio vs coal vs DAQP vs numpy", ``visible_compiled_calls`` wraps
# each of them in a one-line Python function named after it (file "<pinocchio>", "<numpy>",
# ...), whose tottime is then the compiled call plus ~0.1 us of wrapper. Attribute access on
# binding objects (data.oMf[i], placement.translation, res.min_distance) stays invisible and
# is counted in the caller's tottime: it is binding overhead, paid per Python access.

_LIBRARY_FILES = ("<pinocchio>", "<coal>", "<daqp>", "<lapack>", "<numpy>")


def _wrapper(library: str, name: str, fn):
    namespace = {"_f": fn}
    code = compile(f"def {name}(*args, **kwargs):\n    return _f(*args, **kwargs)\n", library, "exec")
    exec(code, namespace)
    wrapped = namespace[name]
    wrapped.__wrapped__ = fn
    return wrapped


class _UfuncProxy:
    """A numpy ufunc whose ``__call__`` is a named Python function; attributes (reduce, at,
    outer, ...) pass through to the ufunc."""

    __slots__ = ("_u",)

    def __init__(self, ufunc):
        self._u = ufunc

    def __getattr__(self, name):
        return getattr(self._u, name)


def _ufunc_proxy(name: str, ufunc):
    namespace = {"_f": ufunc}
    exec(compile(f"def {name}(self, *args, **kwargs):\n    return _f(*args, **kwargs)\n", "<numpy>", "exec"),
         namespace)
    cls = type(f"ufunc_{name}", (_UfuncProxy,), {"__slots__": (), "__call__": namespace[name]})
    return cls(ufunc)


class visible_compiled_calls:
    """Context manager: patch pinocchio, coal, daqp, scipy LAPACK and numpy C entry points
    with named Python wrappers (module attributes only, so only code that looks them up at
    call time, i.e. the package's, is affected). Build the controller *inside* the block:
    the DAQP backend binds ``daqp.solve`` at construction."""

    def __enter__(self):
        import coal
        import daqp
        from scipy.linalg import lapack

        self._saved = []

        def patch(owner, attr, value):
            self._saved.append((owner, attr, getattr(owner, attr)))
            setattr(owner, attr, value)

        for name in dir(pin):
            fn = getattr(pin, name)
            if type(fn).__name__ == "function" and type(fn).__module__ == "Boost.Python":
                library = "<coal>" if name in ("computeDistance", "computeDistances", "computeCollision",
                                               "computeCollisions") else "<pinocchio>"
                patch(pin, name, _wrapper(library, name, fn))
        for cls_name, method in (("DistanceResult", "getNearestPoint1"), ("DistanceResult", "getNearestPoint2")):
            cls = getattr(coal, cls_name)
            patch(cls, method, _wrapper("<coal>", method, getattr(cls, method)))
        patch(daqp, "solve", _wrapper("<daqp>", "solve", daqp.solve))
        patch(lapack, "dsyev", _wrapper("<lapack>", "dsyev", lapack.dsyev))
        for name in dir(np):
            fn = getattr(np, name)
            if isinstance(fn, np.ufunc):
                patch(np, name, _ufunc_proxy(name, fn))
            elif type(fn).__name__ == "_ArrayFunctionDispatcher" and \
                    type(getattr(fn, "_implementation", None)).__name__ == "builtin_function_or_method":
                patch(np, name, _wrapper("<numpy>", name, fn))
        return self

    def __exit__(self, *exc):
        for owner, attr, value in reversed(self._saved):
            setattr(owner, attr, value)
        return False


def library_split(prof: cProfile.Profile) -> list[tuple[str, float, int]]:
    """(category, tottime [s], calls) of an instrumented profile, largest first."""
    stats = pstats.Stats(prof).stats
    totals: dict[str, list[float]] = {}
    for (filename, _line, func), (_cc, nc, tt, _ct, _callers) in stats.items():
        if filename in _LIBRARY_FILES:
            category = {"<pinocchio>": "pinocchio (compiled)", "<coal>": "coal GJK/EPA (pin.computeDistance) + coal results",
                        "<daqp>": "DAQP (daqp.solve)", "<lapack>": "LAPACK dsyev (scipy)",
                        "<numpy>": "numpy ufuncs / C functions"}[filename]
        elif filename == "~":
            if "numpy" in func:
                category = "numpy C methods (ndarray.*, ufunc.reduce, ...)"
            else:
                category = "other builtins (perf_counter, math, ...)"
        elif "/numpy/" in filename or "/scipy/" in filename:
            category = "numpy/scipy Python-level code"
        elif "leadthrough" in filename:
            category = "leadthrough Python code (bytecode + binding attribute access)"
        else:
            category = "other Python code"
        entry = totals.setdefault(category, [0.0, 0])
        entry[0] += tt
        entry[1] += nc
    return sorted(((k, v[0], int(v[1])) for k, v in totals.items()), key=lambda r: -r[1])


def instrumented_profile(cycles: int, model: RobotModel | None = None, progress=None) -> cProfile.Profile:
    prof = cProfile.Profile()
    with visible_compiled_calls():
        run(cycles, model=model, profile=prof, progress=progress)
    return prof


# -- per-function times without a profiler ----------------------------------------------------

# (label, path from the controller, method): inclusive wall time of each call, measured by a
# perf_counter wrapper on the instance (~0.2 us per call added); missing ones are skipped.
TIMED_METHODS = (
    ("supervisor.check_measurement", "supervisor", "check_measurement"),
    ("observer.update", "observer", "update"),
    ("observer pinv (J^T)^+ r", "observer._pinv", "apply"),
    ("voting.update", "voting", "update"),
    ("fsm.update", "fsm", "update"),
    ("controller._axis_reference", "", "_axis_reference"),
    ("task.fill", "task", "fill"),
    ("safety.update (obstacle rows, whole)", "motion.safety", "update"),
    ("  query.compute_from_kinematics (coal loop)", "motion.safety.query", "compute_from_kinematics"),
    ("  safety._fill_links (16 getFrameJacobian)", "motion.safety", "_fill_links"),
    ("  safety._damper (rows)", "motion.safety", "_damper"),
    ("bounds.update (joint limits, 26c)", "motion.bounds", "update"),
    ("motion.solve (motion + redundancy, whole)", "motion", "solve"),
    ("  cap.update (axis speed cap)", "motion.cap", "update"),
    ("  qp.build (26)", "motion.qp", "build"),
    ("  qp._speed_norm_rows", "motion.qp", "_speed_norm_rows"),
    ("  qp._task_cost_and_bounds", "motion.qp", "_task_cost_and_bounds"),
    ("  motion backend.solve (DAQP + marshalling + verify)", "motion.qp._solver", "solve"),
    ("  redundancy.solve (whole)", "motion.redundancy", "solve"),
    ("    redundancy backend.solve", "motion.redundancy._solver", "solve"),
    ("references.step (28, 29)", "references", "step"),
    ("kin.update (reference kinematics)", "kin", "update"),
    ("  kin._update_capsules (end points + Jacobians)", "kin", "_update_capsules"),
    ("controller._anti_windup (30, 31)", "", "_anti_windup"),
)


def function_times(cycles: int, model: RobotModel | None = None, progress=None) -> list[dict]:
    """Median and mean inclusive time [us] per call, and calls per cycle, of TIMED_METHODS,
    plus the backends' daqp.solve and verification, over ``cycles`` benchmark cycles."""
    import leadthrough.qp.backends as backends_module

    samples: dict[str, list[float]] = {}
    perf = time.perf_counter
    saved = []

    def timed(label, fn):
        bucket = samples.setdefault(label, [])
        append = bucket.append

        def wrapper(*args, **kwargs):
            t0 = perf()
            try:
                return fn(*args, **kwargs)
            finally:
                append(perf() - t0)
        return wrapper

    def instrument(ctl):
        for label, path, method in TIMED_METHODS:
            obj = ctl
            try:
                for part in filter(None, path.split(".")):
                    obj = getattr(obj, part)
                fn = getattr(obj, method)
            except AttributeError:
                continue
            if obj is None:
                continue
            setattr(obj, method, timed(label, fn))
        for label, backend in (("  motion daqp.solve (Python wrapper + C)", ctl.motion.qp._solver),
                               ("    redundancy daqp.solve (Python wrapper + C)", ctl.motion.redundancy._solver)):
            if hasattr(backend, "_daqp_solve"):
                backend._daqp_solve = timed(label, backend._daqp_solve)
        saved.append((backends_module, "constraint_violation", backends_module.constraint_violation))
        backends_module.constraint_violation = timed("backends verify (constraint_violation)",
                                                     backends_module.constraint_violation)

    try:
        run(cycles, model=model, progress=progress, instrument=instrument)
    finally:
        for owner, attr, value in saved:
            setattr(owner, attr, value)
    total = cycles + WARMUP_CYCLES
    order = [label for label, _, _ in TIMED_METHODS]
    out = []
    for label in sorted(samples, key=lambda k: order.index(k) if k in order else len(order)):
        t = np.array(samples[label])
        if t.size == 0:
            continue
        out.append({"function": label, "calls_per_cycle": round(t.size / total, 2),
                    "median_us": _us(np.median(t)), "mean_us": _us(t.mean()),
                    "per_cycle_us": _us(t.sum() / total)})
    return out
