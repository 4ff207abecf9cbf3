"""An arm let go beside an obstacle comes to rest (issue 14, the defect that made the convex
link geometry opt-in in 47cd2b9): after a push ends, every joint reference speed falls below
1e-3 rad/s within 0.5 s and stays there, with the links' convex geometry (and capsules).

Before the fix, the Panda pushed +x beside the pendant's box (the elbow turned aside by joints
1 and 3 near q2 = 0) kept turning joints 1 and 3 at rest: the redundancy QP's pull to the
start posture ran at 0.19 rad/s 0.5 s after the push and 0.06 rad/s 2.7 s after it."""

import numpy as np
import pinocchio as pin
import pytest

from leadthrough.controller import BlockTracer
from leadthrough.io.robot_files import load_robot
from leadthrough.motion.distances import DistanceQuery
from leadthrough.motion.obstacles import BoxObstacle
from leadthrough.scenario import run_scenario, scenario_from_dict

PUSH_END = 1.3    # [s] the push lasts from 0.3 s to here
SETTLE = 0.5      # [s] every |qd_ref| below REST_SPEED this long after the push's end ...
HOLD = 1.0        # [s] ... and until the end of the run, this long after that
REST_SPEED = 1e-3  # [rad/s]
CLEARANCE = 0.05  # [m]
BOX_SIZE = [0.2, 0.1, 0.3]  # [m] the pendant's default box
PENDANT_BOX = [0.22, -0.21, 0.64]


def run(robot: str, center, force, geometry: str = "convex"):
    """The joint reference speeds [rad/s] (cycles, n) and their times [s] of a push of
    ``force`` [N] from 0.3 s to PUSH_END beside a box at ``center`` [m], then hands off."""
    scenario = scenario_from_dict({
        "name": "rest", "duration": PUSH_END + SETTLE + HOLD, "robot": {"model": robot},
        "controller": {"friction": "nominal", "clearance": CLEARANCE, "link_geometry": geometry},
        "obstacles": [{"box": {"center": list(map(float, center)), "size": BOX_SIZE}}],
        "operator": [{"from": 0.3, "to": PUSH_END, "force": list(map(float, force))}]})
    tracer = BlockTracer(load_robot(robot).n)
    result = run_scenario(scenario, tracer=tracer)
    assert result.metrics["status"] == "ok"
    trace = tracer.arrays()
    return trace["measurement.t"], trace["motion.qd_ref"], trace


def settled_speed(t, qd_ref) -> float:
    """[rad/s] the largest joint reference speed from PUSH_END + SETTLE to the end."""
    return float(np.abs(qd_ref[t >= PUSH_END + SETTLE]).max())


@pytest.mark.parametrize("geometry", ["convex", "capsules"])
def test_the_panda_let_go_beside_the_pendants_box_comes_to_rest(geometry):
    t, qd_ref, trace = run("panda", PENDANT_BOX, [12.0, 0.0, 0.0], geometry)
    during = np.abs(qd_ref[(t > 0.3) & (t < PUSH_END)]).max()
    assert during > 0.5  # the push moved the arm (the elbow turned aside near the box)
    assert trace["motion.rows"][t < PUSH_END].max() > 0  # with the box's rows active
    assert settled_speed(t, qd_ref) < REST_SPEED


def _box_near_the_arm(model, rng) -> np.ndarray:
    """A box centre [m] whose box is 6-15 cm (convex geometry) from a random moving link of
    ``model`` at its start pose, beside it horizontally, and farther than the clearance from
    every capsule (the start-pose check)."""
    data = model.new_data()
    pin.forwardKinematics(model.pin_model, data, model.configuration(model.home))
    query = DistanceQuery(model, [BoxObstacle([0, 0, 5.0], BOX_SIZE)], geometry="convex", witnesses=False)
    for _ in range(200):
        body = model.convex_bodies[rng.integers(len(model.convex_bodies))]
        anchor = data.oMi[body.joint].act(body.placement[:3, 3])
        if anchor[2] < 0.25:  # above the base and the floor
            continue
        phi = rng.uniform(0, 2 * np.pi)
        direction = np.array([np.cos(phi), np.sin(phi), 0.0])
        gap = rng.uniform(0.06, 0.15)
        half = 0.5 * np.abs(direction) @ BOX_SIZE
        center = anchor + (gap + half) * direction + [0.0, 0.0, rng.uniform(-0.1, 0.1)]
        box = BoxObstacle(center, BOX_SIZE)
        query = DistanceQuery(model, [box], geometry="convex", witnesses=False)
        convex = query.compute_from_kinematics(data).min_distance
        capsules = DistanceQuery(model, [box], witnesses=False).compute(
            model.capsule_segments(model.home)).min_distance
        if 0.06 <= convex <= 0.15 and capsules > CLEARANCE + 0.005:
            return center
    raise AssertionError("no box position found")


ARMS = [("panda", 1), ("panda", 2), ("panda", 3), ("xarm7", 1), ("xarm7", 2), ("kinova", 1), ("ur5", 1),
        ("ur5", 2)]


@pytest.mark.parametrize("robot, seed", ARMS)
def test_an_arm_let_go_beside_a_random_box_comes_to_rest(robot, seed):
    """Random box positions beside the arm's links and random push directions (12-16 N),
    on 7-joint arms (the redundancy QP's null space) and a 6-joint one."""
    rng = np.random.default_rng(seed)
    model = load_robot(robot)
    center = _box_near_the_arm(model, rng)
    direction = rng.normal(size=3)
    force = rng.uniform(12.0, 16.0) * direction / np.linalg.norm(direction)
    t, qd_ref, trace = run(robot, center, force)
    assert np.abs(qd_ref[(t > 0.3) & (t < PUSH_END)]).max() > 0.02  # the push moved it
    assert settled_speed(t, qd_ref) < REST_SPEED, (center, force)
