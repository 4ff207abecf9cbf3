"""Figures of a run in the style of the paper's Figs. 6-17.

Each function takes a :class:`~leadthrough.scenario.runlog.RunLog` and writes one PNG.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

STATE_LABELS = {0: "#0 off", 1: "#1 stop", 2: "#2 X", 3: "#3 Y", 4: "#4 Z", 5: "#5 rX", 6: "#6 rY", 7: "#7 rZ"}
COMPONENT_COLORS = ("black", "dimgray", "darkgray")


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(plt, fig, path: Path, title: str) -> Path:
    """Title, lay out, write (110 dpi) and close a figure; returns its path."""
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _state_band(ax, t: np.ndarray, state: np.ndarray) -> None:
    """The state machine's state over time, as labelled spans on top of an axis."""
    if t.size == 0:
        return
    changes = np.flatnonzero(np.diff(state)) + 1
    starts = np.r_[0, changes]
    ends = np.r_[changes, t.size - 1]
    for a, b in zip(starts, ends):
        s = int(state[a])
        ax.axvspan(t[a], t[b], ymin=0.92, ymax=1.0, color=f"C{s % 10}", alpha=0.5, lw=0)
        if t[b] - t[a] > 0.04 * (t[-1] - t[0] + 1e-9):
            ax.text(0.5 * (t[a] + t[b]), 1.01, STATE_LABELS.get(s, str(s)), transform=ax.get_xaxis_transform(),
                    ha="center", va="bottom", fontsize=7)


def wrench_motion(log, path: Path, title: str, rotation: bool) -> Path:
    """Estimated force (moment), TCP velocity (angular velocity) and position, state on top
    (paper Figs. 7, 8, 11, 12, 17)."""
    plt = _plt()
    k = log.count
    t = log.t[:k]
    part = slice(3, 6) if rotation else slice(0, 3)
    rows = 2 if rotation else 3
    fig, axes = plt.subplots(rows, 1, figsize=(9, 2.4 * rows + 0.6), sharex=True)
    est = log.wrench_estimate[:k, part]
    app = log.wrench_applied[:k, part]
    for i, name in enumerate("XYZ"):
        axes[0].plot(t, est[:, i], color=COMPONENT_COLORS[i], lw=1.2, label=f"{name} estimated")
        axes[0].plot(t, app[:, i], color=COMPONENT_COLORS[i], lw=0.8, ls="--", label=f"{name} applied")
    axes[0].set_ylabel("moment [N m]" if rotation else "force [N]")
    axes[0].legend(fontsize=7, ncol=3, loc="lower right")
    _state_band(axes[0], t, log.state[:k])
    vel = log.tcp_twist[:k, part]
    scale = np.degrees(1.0) if rotation else 1.0
    for i, name in enumerate("XYZ"):
        axes[1].plot(t, vel[:, i] * scale, color=COMPONENT_COLORS[i], lw=1.2, label=name)
    axes[1].set_ylabel("angular velocity [deg/s]" if rotation else "TCP velocity [m/s]")
    axes[1].legend(fontsize=7, ncol=3, loc="lower right")
    if not rotation:
        pos = log.tcp_position[:k]
        for i, name in enumerate("XYZ"):
            axes[2].plot(t, pos[:, i], color=COMPONENT_COLORS[i], lw=1.2, label=name)
        axes[2].set_ylabel("TCP position [m]")
        axes[2].legend(fontsize=7, ncol=3, loc="lower right")
    axes[-1].set_xlabel("time [s]")
    return _save(plt, fig, path, title)


def speed_norms(log, path: Path, v_max: float, w_max_deg: float, title: str) -> Path:
    """TCP linear and angular speed norms against their limits (Figs. 9, 10, 13, 14)."""
    plt = _plt()
    k = log.count
    t = log.t[:k]
    fig, axes = plt.subplots(2, 1, figsize=(9, 4.6), sharex=True)
    axes[0].plot(t, np.linalg.norm(log.tcp_twist[:k, :3], axis=1), color="gray", label="|v|")
    axes[0].axhline(v_max, color="black", ls="--", label="limit")
    axes[0].set_ylabel("linear speed [m/s]")
    axes[1].plot(t, np.degrees(np.linalg.norm(log.tcp_twist[:k, 3:], axis=1)), color="gray", label="|w|")
    axes[1].axhline(w_max_deg, color="black", ls="--", label="limit")
    axes[1].set_ylabel("angular speed [deg/s]")
    axes[1].set_xlabel("time [s]")
    for ax in axes:
        ax.legend(fontsize=7, loc="upper right")
    return _save(plt, fig, path, title)


def distances(log, path: Path, clearance: float, title: str) -> Path:
    """Smallest robot-obstacle distance against the clearance (Exp. 3)."""
    plt = _plt()
    k = log.count
    t = log.t[:k]
    fig, ax = plt.subplots(figsize=(9, 3))
    ax.plot(t, log.min_distance[:k], color="gray", label="min distance (simulated robot)")
    ax.axhline(clearance, color="black", ls="--", label="clearance")
    ax.set_ylabel("distance [m]")
    ax.set_xlabel("time [s]")
    ax.legend(fontsize=7)
    return _save(plt, fig, path, title)


def timing_histogram(log, path: Path, title: str, block_names: tuple[str, ...]) -> Path:
    """Histogram of the cycle time and of the QP time (paper Fig. 6)."""
    plt = _plt()
    k = log.count
    cycle = log.cycle_time[:k] * 1e6
    fig, ax = plt.subplots(figsize=(7, 3.2))
    bins = np.linspace(0.0, max(float(np.percentile(cycle, 99.5)) * 1.1, 1.0), 60) if k else 10
    ax.hist(cycle, bins=bins, color="gray", alpha=0.8, label="whole cycle")
    qp_cols = [i for i, b in enumerate(block_names) if b in ("motion_qp", "redundancy_qp")]
    if qp_cols:
        qp = log.block_time[:k][:, qp_cols].sum(axis=1) * 1e6
        ax.hist(qp, bins=bins, color="black", alpha=0.6, label="QPs (26) + (27)")
    ax.set_xlabel("time [us]")
    ax.set_ylabel("cycles")
    ax.legend(fontsize=7)
    return _save(plt, fig, path, title)
