"""Per-control-cycle record of a run: preallocated arrays, written to ``log.csv``.

:class:`RunLogger` fills a :class:`RunLog` as an observer of the control loop. With a
simulated robot the truth columns are the simulator's; on a real robot they are computed
from the measured joints through the model (there is no other truth).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from ..io.files import atomic_writer
from ..loop.observer import LoopObserver

AXIS_NAMES = ("x", "y", "z")
SAFETY_NAMES = {0: "continue", 1: "hold", 2: "brake", 3: "protective_stop"}


class RunLog:
    """Arrays with one row per control cycle (``count`` rows filled).

    Measured (as the controller received them; nan when no sample arrived): q, qd, tau.
    Truth (from the simulator): q_true, qd_true, wrench_applied, tcp_position, tcp_rotation
    (3x3), tcp_twist, min_distance (plant geometry), contacts. Controller: wrench_estimate,
    q_ref, qd_ref, model_distance (its own link geometry), state, majority (-1 none), axis,
    qp_status (the motion status), safety, cycle_time [s], block times. Grows as needed.
    """

    def __init__(self, cycles: int, n: int, joint_names: tuple[str, ...], block_names: tuple[str, ...] = ()):
        self.capacity = cycles
        self.n = n
        self.joint_names = joint_names
        self.block_names = block_names
        self.count = 0
        self.t = np.zeros(cycles)
        self.q = np.zeros((cycles, n))
        self.qd = np.zeros((cycles, n))
        self.tau = np.zeros((cycles, n))
        self.q_true = np.zeros((cycles, n))
        self.qd_true = np.zeros((cycles, n))
        self.q_ref = np.zeros((cycles, n))
        self.qd_ref = np.zeros((cycles, n))
        self.wrench_estimate = np.zeros((cycles, 6))
        self.wrench_applied = np.zeros((cycles, 6))
        self.tcp_position = np.zeros((cycles, 3))
        self.tcp_rotation = np.zeros((cycles, 3, 3))
        self.tcp_twist = np.zeros((cycles, 6))
        self.min_distance = np.full(cycles, np.nan)
        self.model_distance = np.full(cycles, np.nan)
        self.contacts = np.zeros(cycles, dtype=int)
        self.state = np.zeros(cycles, dtype=int)
        self.majority = np.full(cycles, -1, dtype=int)
        self.axis = np.full(cycles, -1, dtype=int)
        self.qp_status = np.zeros(cycles, dtype=int)
        self.safety = np.zeros(cycles, dtype=int)
        self.enable = np.zeros(cycles, dtype=bool)
        self.orientation = np.zeros(cycles, dtype=bool)
        self.segment = np.full(cycles, -1, dtype=int)
        self.cycle_time = np.zeros(cycles)
        self.block_time = np.zeros((cycles, len(block_names)))

    _ARRAYS = ("t", "q", "qd", "tau", "q_true", "qd_true", "q_ref", "qd_ref", "wrench_estimate",
               "wrench_applied", "tcp_position", "tcp_rotation", "tcp_twist", "min_distance",
               "model_distance", "contacts", "state", "majority", "axis", "qp_status", "safety",
               "enable", "orientation", "segment", "cycle_time", "block_time")

    def grow(self) -> None:
        """Double the capacity (a session of unknown length)."""
        for name in self._ARRAYS:
            old = getattr(self, name)
            new = np.empty((max(2 * len(old), 64),) + old.shape[1:], dtype=old.dtype)
            new[:len(old)] = old
            setattr(self, name, new)
        self.capacity = len(self.t)

    def trimmed(self, name: str) -> np.ndarray:
        return getattr(self, name)[: self.count]

    def write_csv(self, path: Path, status_names: dict[int, str] | None = None,
                  state_names: dict[int, str] | None = None) -> None:
        names = self.joint_names
        header = ["t", "state", "majority", "enable", "orientation", "segment", "qp_status", "safety"]
        header += [f"q_{j}" for j in names] + [f"qd_{j}" for j in names] + [f"tau_{j}" for j in names]
        header += [f"q_ref_{j}" for j in names] + [f"qd_ref_{j}" for j in names]
        header += [f"est_{c}" for c in ("fx", "fy", "fz", "mx", "my", "mz")]
        header += [f"applied_{c}" for c in ("fx", "fy", "fz", "mx", "my", "mz")]
        header += ["tcp_x", "tcp_y", "tcp_z", "tcp_qw", "tcp_qx", "tcp_qy", "tcp_qz"]
        header += [f"tcp_{c}" for c in ("vx", "vy", "vz", "wx", "wy", "wz")]
        header += ["min_distance", "model_distance", "contacts", "cycle_time_us"]
        header += [f"{b}_us" for b in self.block_names]
        k = self.count
        quats = _quaternions(self.tcp_rotation[:k])
        status_names = status_names or {}
        state_names = state_names or {}
        with atomic_writer(path, newline="") as fh:  # a whole log.csv or none, never a half one
            writer = csv.writer(fh)
            writer.writerow(header)
            for i in range(k):
                row = [f"{self.t[i]:.6f}", state_names.get(int(self.state[i]), int(self.state[i])),
                       AXIS_NAMES[self.majority[i]] if self.majority[i] >= 0 else "",
                       int(self.enable[i]), int(self.orientation[i]), int(self.segment[i]),
                       status_names.get(int(self.qp_status[i]), int(self.qp_status[i])),
                       SAFETY_NAMES.get(int(self.safety[i]), int(self.safety[i]))]
                for arr in (self.q, self.qd, self.tau, self.q_ref, self.qd_ref, self.wrench_estimate,
                            self.wrench_applied):
                    row += [f"{v:.9g}" for v in arr[i]]
                row += [f"{v:.9g}" for v in self.tcp_position[i]] + [f"{v:.9g}" for v in quats[i]]
                row += [f"{v:.9g}" for v in self.tcp_twist[i]]
                d, dm = self.min_distance[i], self.model_distance[i]
                row += ["" if np.isnan(d) else f"{d:.9g}", "" if not np.isfinite(dm) else f"{dm:.9g}",
                        int(self.contacts[i]), f"{self.cycle_time[i] * 1e6:.2f}"]
                row += [f"{v * 1e6:.2f}" for v in self.block_time[i]]
                writer.writerow(row)


def _quaternions(rotations: np.ndarray) -> np.ndarray:
    """(w, x, y, z) unit quaternions of rotation matrices."""
    from scipy.spatial.transform import Rotation

    if len(rotations) == 0:
        return np.zeros((0, 4))
    xyzw = Rotation.from_matrix(rotations).as_quat()
    return np.column_stack([xyzw[:, 3], xyzw[:, :3]])


class RunLogger(LoopObserver):
    """Fills ``log`` (a :class:`RunLog`) every cycle of the loop. ``model``: the controller's
    robot model, for the TCP of a robot without truth.

    A cycle with a sample and a truth (every cycle of a simulated robot that delivered one)
    has its vector columns copied into one row of a staging table in one call; the rows are
    copied into the log's arrays at :meth:`flush`, which the loop's ``on_stop`` calls (so the
    log is complete when the loop returns; while it runs, its vector columns of staged rows
    are not yet written). The values are the same either way."""

    STAGED = ("q", "qd", "tau", "q_ref", "qd_ref", "wrench_estimate", "q_true", "qd_true", "wrench_applied",
              "tcp_position", "tcp_rotation", "tcp_twist", "block_time")

    def __init__(self, log: RunLog, model):
        self.log = log
        self.model = model
        widths = [int(np.prod(getattr(log, name).shape[1:], dtype=int)) for name in self.STAGED]
        edges = np.concatenate([[0], np.cumsum(widths)]).astype(int)
        self._columns = [(name, int(a), int(b)) for name, a, b in zip(self.STAGED, edges[:-1], edges[1:])]
        self._table = np.zeros((log.capacity, int(edges[-1])))
        self._staged = np.zeros(log.capacity, dtype=bool)

    def on_cycle(self, loop, record) -> None:
        log = self.log
        k = record.k
        if k >= log.capacity:
            self._grow()
        m, cmd, truth = record.measurement, record.command, record.truth
        log.t[k] = record.t
        if m is not None and truth is not None:
            np.concatenate((m.q, m.qd, m.tau, cmd.q_ref, cmd.qd_ref, cmd.wrench, truth.q, truth.qd, truth.wrench,
                            truth.tcp_position, truth.tcp_rotation.reshape(-1), truth.tcp_twist, cmd.timing),
                           out=self._table[k])
            self._staged[k] = True
            log.model_distance[k] = cmd.min_distance
            self._truth_scalars(k, truth)
        else:
            self._staged[k] = False
            if m is not None:
                log.q[k] = m.q
                log.qd[k] = m.qd
                log.tau[k] = m.tau
            else:
                log.q[k] = log.qd[k] = log.tau[k] = np.nan
            log.q_ref[k] = cmd.q_ref
            log.qd_ref[k] = cmd.qd_ref
            log.wrench_estimate[k] = cmd.wrench
            log.model_distance[k] = cmd.min_distance
            if truth is not None:
                log.q_true[k] = truth.q
                log.qd_true[k] = truth.qd
                log.wrench_applied[k] = truth.wrench
                log.tcp_position[k] = truth.tcp_position
                log.tcp_rotation[k] = truth.tcp_rotation
                log.tcp_twist[k] = truth.tcp_twist
                self._truth_scalars(k, truth)
            else:
                if k > 0 and self._staged[k - 1]:
                    self.flush()  # it may repeat the last row
                self._from_measurement(k, m)
            log.block_time[k] = cmd.timing
        log.state[k] = int(cmd.state)
        log.majority[k] = -1 if cmd.majority is None else cmd.majority
        log.axis[k] = -1 if cmd.axis is None else cmd.axis
        log.qp_status[k] = int(cmd.motion_status)
        log.safety[k] = int(cmd.safety)
        log.cycle_time[k] = cmd.cycle_time
        log.count = k + 1

    def _truth_scalars(self, k: int, truth) -> None:
        log = self.log
        log.min_distance[k] = truth.min_distance
        log.contacts[k] = truth.contacts
        log.enable[k] = truth.enabled
        log.orientation[k] = truth.orientation
        log.segment[k] = truth.segment

    def on_stop(self, loop, result) -> None:
        self.flush()

    def flush(self) -> None:
        """Copy the staged rows into the log's arrays."""
        log = self.log
        rows = np.flatnonzero(self._staged[:log.count])
        if rows.size:
            for name, a, b in self._columns:
                column = getattr(log, name)
                column[rows] = self._table[rows, a:b].reshape((rows.size,) + column.shape[1:])
        self._staged[:] = False

    def _grow(self) -> None:
        self.flush()
        self.log.grow()
        table = np.zeros((self.log.capacity, self._table.shape[1]))
        self._table = table
        self._staged = np.zeros(self.log.capacity, dtype=bool)

    def _from_measurement(self, k: int, m) -> None:
        """No simulator: the 'truth' columns from the measured joints (nothing is applied)."""
        log = self.log
        if m is None:  # nothing arrived: repeat the last row's state
            j = max(k - 1, 0)
            for name in ("q_true", "qd_true", "tcp_position", "tcp_rotation", "tcp_twist", "enable", "orientation"):
                getattr(log, name)[k] = getattr(log, name)[j]
        else:
            log.q_true[k] = m.q
            log.qd_true[k] = m.qd
            if np.all(np.isfinite(m.q)) and np.all(np.isfinite(m.qd)):
                pose = self.model.tcp_pose(m.q)
                log.tcp_position[k] = pose.position
                log.tcp_rotation[k] = pose.rotation
                log.tcp_twist[k] = self.model.tcp_twist(m.q, m.qd)
            else:
                log.tcp_position[k] = log.tcp_position[max(k - 1, 0)]
                log.tcp_rotation[k] = log.tcp_rotation[max(k - 1, 0)]
                log.tcp_twist[k] = 0.0
            log.enable[k] = m.enabled
            log.orientation[k] = m.orientation
        log.wrench_applied[k] = np.nan
        log.min_distance[k] = np.nan
        log.contacts[k] = 0
        log.segment[k] = -1
