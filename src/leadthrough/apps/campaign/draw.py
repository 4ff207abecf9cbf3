"""The random scenario of one campaign run, drawn from its seed alone.

Run ``seed`` of a campaign over the robots ``robots`` uses ``robots[seed % len(robots)]``
(every robot gets the same share of the runs, and a run is re-run alone with ``--runs 1
--seed SEED --robot ROBOT``) and the scenario :func:`random_scenario` draws from ``seed``:

* a start pose within 0.3 rad of the robot's home (clear of the joint limits);
* up to three boxes placed close to the arm's links, clear of the clearance by 2 cm at least
  (and of the fixed base by the clearance), and in half the runs a box in front of the tool,
  its face 3-12 cm beyond the clearance;
* two to four operator segments: pushes along an axis with cross-talk, pushes aimed at a box
  (the axis from the tool to the nearest point of the box), pushes along a face of a box (an
  axis parallel to the face nearest to the tool), turns, goals, releases of the enabling
  device; with a box in front of the tool the first two segments push into it and then along
  its face, the case of issue 14;
* up to two injected faults.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ...io.robot_files import bundled_robot_names, load_robot
from ...robot.convex import box_convex
from ...robot.model import NORMAL_PUSH_FORCE, NORMAL_PUSH_TORQUE
from ...sim.faults import FAULT_KINDS

CLEARANCE = 0.05  # [m] every run's clearance
# [m] a drawn box is at least this much beyond the clearance from every link capsule; the
# capsules enclose the convex bodies (the controller's default geometry), so the same draw
# holds for either geometry and the seeds draw the same scenarios as before convex was the default
MIN_GAP = 0.02
SEGMENT_SAMPLES = 41  # points per capsule axis for the drawing's distance check

_models: dict[str, object] = {}


def default_robots() -> list[str]:
    """Every bundled arm (``leadthrough.robots``)."""
    return bundled_robot_names()


def robot_spec(text: str) -> str:
    """A bundled robot's name as it is, a robot file as an absolute path (so a campaign's
    scenario files and a resumed campaign find it from anywhere)."""
    if text in bundled_robot_names():
        return text
    return str(Path(text).expanduser().resolve())


def model_for(spec: str):
    """The robot model of ``spec`` (loaded once per process)."""
    model = _models.get(spec)
    if model is None:
        model = _models[spec] = load_robot(spec)
    return model


def robot_for(seed: int, robots: list[str]) -> str:
    return robots[seed % len(robots)]


def _point_box_distance(points: np.ndarray, center: np.ndarray, half: np.ndarray) -> np.ndarray:
    outside = np.maximum(np.abs(points - center) - half, 0.0)
    return np.linalg.norm(outside, axis=-1)


def capsule_box_distances(model, q: np.ndarray, center: np.ndarray, size: np.ndarray) -> np.ndarray:
    """[m] per link capsule: the distance of its surface to an axis-aligned box (sampled along
    the capsule's axis; within 6 mm of the exact value for links up to 0.5 m)."""
    segments = model.capsule_segments(q)  # (k, 2, 3)
    s = np.linspace(0.0, 1.0, SEGMENT_SAMPLES)[None, :, None]
    points = segments[:, :1, :] + s * (segments[:, 1:, :] - segments[:, :1, :])  # (k, S, 3)
    d = _point_box_distance(points, center, 0.5 * size).min(axis=1)
    radii = np.array([c.radius for c in model.capsules])
    return d - radii


def base_box_distance(model, center: np.ndarray, size: np.ndarray) -> float:
    """[m] the smallest distance from an axis-aligned box to the robot's fixed base geometry
    (inf without any): coal, on the base's convex bodies."""
    import coal

    bodies = model.base_bodies
    if not bodies:
        return math.inf
    box, _, keep = box_convex(0.5 * np.asarray(size, dtype=float))
    at = coal.Transform3s(np.eye(3), np.asarray(center, dtype=float))
    best = math.inf
    for body in bodies:
        result = coal.DistanceResult()
        placement = coal.Transform3s(body.placement[:3, :3], body.placement[:3, 3])
        best = min(best, coal.distance(body.shape, placement, box, at, coal.DistanceRequest(), result))
    del keep
    return best


def _clear(model, q0, center, size) -> bool:
    """A drawn box leaves every link capsule free by the clearance and MIN_GAP, is above the
    floor, and keeps the clearance from the fixed base (which no controller can move away:
    on a mobile robot's arm the drawn boxes would otherwise land against its torso)."""
    return bool(np.all(capsule_box_distances(model, q0, center, size) > CLEARANCE + MIN_GAP)
                and center[2] - 0.5 * size[2] > -0.05
                and base_box_distance(model, center, size) > CLEARANCE)


def _nearest_point(center: np.ndarray, size: np.ndarray, point: np.ndarray) -> np.ndarray:
    return np.clip(point, center - 0.5 * size, center + 0.5 * size)


def random_scenario(seed: int, robot: str = "panda") -> dict:
    """A scenario table (the file format, docs/scenarios.md) drawn from ``seed`` for ``robot``
    (a bundled name or a robot file's absolute path, see :func:`robot_spec`)."""
    rng = np.random.default_rng(seed)
    model = model_for(robot)
    margin = np.minimum(0.25, 0.25 * (model.q_max - model.q_min))
    lo, hi = model.q_min + margin, model.q_max - margin
    q0 = np.clip(np.array(model.home) + rng.uniform(-0.3, 0.3, model.n), lo, hi)
    tcp = model.tcp_pose(q0).position
    segments_xyz = model.capsule_segments(q0)
    boxes: list[dict] = []
    for _ in range(rng.integers(0, 4)):  # boxes close to the links
        for _attempt in range(20):
            link = int(rng.integers(min(2, len(model.capsules) - 1), len(model.capsules)))
            a, b = segments_xyz[link]
            point = a + rng.uniform() * (b - a)
            direction = rng.normal(size=3)
            direction[2] = abs(direction[2]) * 0.3 if point[2] < 0.3 else direction[2]
            direction /= np.linalg.norm(direction)
            size = rng.uniform(0.05, 0.2, 3)
            gap = CLEARANCE + rng.uniform(0.03, 0.15)
            center = point + direction * (model.capsules[link].radius + gap + 0.5 * float(np.abs(direction) @ size))
            if _clear(model, q0, center, size):
                boxes.append({"center": center, "size": size})
                break
    front = None
    if rng.uniform() < 0.5:  # a box in front of the tool: a face to push into and slide along
        for _attempt in range(20):
            axis = int(rng.integers(3))
            sign = float(rng.choice([-1.0, 1.0]))
            size = rng.uniform(0.08, 0.3, 3)
            gap = CLEARANCE + rng.uniform(0.03, 0.12)
            center = tcp.copy()
            center[axis] += sign * (gap + 0.5 * size[axis])
            center += np.delete(np.eye(3), axis, axis=0).T @ (rng.uniform(-0.3, 0.3, 2) * np.delete(size, axis))
            if _clear(model, q0, center, size):
                front = {"center": center, "size": size}
                boxes.append(front)
                break
    operator, t = [], 0.4
    count = int(rng.integers(2, 5))
    plan = (["toward", "along"] if front is not None and rng.uniform() < 0.7 else [])
    for i in range(count):
        if i < len(plan):
            kind = plan[i]
        else:
            kinds = ["push", "toward", "along", "turn", "goal", "release"] if boxes else \
                ["push", "push", "push", "turn", "goal", "release"]
            kind = str(rng.choice(kinds, p=[0.25, 0.15, 0.15, 0.2, 0.15, 0.1]))
        length = float(rng.uniform(0.8, 2.0))
        seg = {"from": round(t, 3), "to": round(t + length, 3)}
        if kind in ("push", "toward", "along", "turn"):
            axis = int(rng.integers(3))
            sign = float(rng.choice([-1.0, 1.0]))
            if kind in ("toward", "along"):
                box = front if (front is not None and i < len(plan)) else boxes[int(rng.integers(len(boxes)))]
                toward = _nearest_point(box["center"], box["size"], tcp) - tcp
                normal = int(np.argmax(np.abs(toward)))
                if kind == "toward":
                    axis, sign = normal, math.copysign(1.0, toward[normal])
                else:  # parallel to the face the tool is nearest to
                    axis = int(rng.choice([j for j in range(3) if j != normal]))
            vec = rng.uniform(-0.3, 0.3, 3)
            vec[axis] = sign
            scale = (rng.uniform(0.5 * NORMAL_PUSH_TORQUE, NORMAL_PUSH_TORQUE) if kind == "turn" else
                     rng.uniform(8.0, NORMAL_PUSH_FORCE))
            seg["torque" if kind == "turn" else "force"] = (vec * scale).round(3).tolist()
            seg["orientation"] = kind == "turn"
        elif kind == "goal":
            seg["goal"] = (tcp + rng.uniform(-0.2, 0.2, 3)).round(4).tolist()
        else:
            seg["enable"] = False
            seg["to"] = round(t + 0.3, 3)
        operator.append(seg)
        t = seg["to"] + float(rng.uniform(0.3, 0.6))
    duration = round(t + 0.3, 3)
    faults = []
    for _ in range(rng.integers(0, 3)):
        kind = str(rng.choice(FAULT_KINDS))
        fault = {"at": round(float(rng.uniform(0.5, duration - 0.2)), 3), "kind": kind,
                 "cycles": int(rng.integers(1, 10))}
        if kind in ("nan", "spike"):
            fault["signal"] = str(rng.choice(["q", "qd", "tau"]))
            fault["joint"] = int(rng.integers(1, model.n + 1))
        elif kind == "jump":
            fault["joint"] = int(rng.integers(1, model.n + 1))
        faults.append(fault)
    return {"name": f"campaign-{seed}", "duration": duration,
            "robot": {"model": robot, "q0": q0.round(5).tolist()},
            "plant": {"seed": int(seed % 2**31), "inertia_error": 0.05},
            "controller": {"friction": "nominal", "clearance": CLEARANCE},
            "obstacles": [{"box": {"center": b["center"].round(4).tolist(), "size": b["size"].round(4).tolist()}}
                          for b in boxes],
            "operator": operator, "faults": faults}
