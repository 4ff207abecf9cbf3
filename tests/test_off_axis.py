"""The tool stays on its axis in the campaign runs that left it (issue 14 item 5).

Two causes, each with a test that fails without its fix:

* the joint servo's integral action was slow (w^2 / 8, pole -0.11 w; now 3 w^2 / 16): while an
  axis motion slowed down, the joints lagged the changing static friction by different amounts
  and the true tool left its axis by 0.11-0.16 mm while the commanded one stayed within 2 um
  (campaign seeds 1006 xarm7: 27 off-axis cycles, 1064 kinova: 15, 1070 xarm7: 12, 1078 xarm7: 14);
* the axis speed cap let each joint brake as hard as its own acceleration limit allowed, when
  the axis itself could brake only as hard as its slowest joint: the TALOS arm's wrist near its
  limit needed a deceleration its shoulder (2 rad/s^2) could not follow, and the relaxed QP took
  the commanded tool 2.2 mm off its axis over 77 cycles (seed 1074);
* the cap's stopping speed sqrt(2 a room) ignored the discrete step: a joint following it arrived
  where the joint bounds (26c) forced full braking, and the relaxed QP took the tool 0.2 mm off
  its axis (seeds 1017 panda: 20 cycles, 1023 z1: 22);
* a dropped sample held the last position at zero velocity, a stop at each servo's bandwidth
  (seed 1081 panda: 0.55 mm); the simulated drive now brakes the reference along its path;
* the servo's 40 Hz loops gave way to the operator's hand as it let go or built up (20 N along
  the axis, 10 N across it, changing within 80 ms): the true tool left its axis by 0.11-0.16 mm,
  the commanded one stayed within 2 um (seeds 10012, 10196, 10268, 10876 ur3; 10176, 10360,
  10512, 10544, 10704 kinova); the servo's bandwidth is now 60 Hz;
* on convex link geometry, a curved hull's vertices between the witness and the kept extremes
  of its near-vertex rows were bounded by no row, and rows switched on 1 cm from the clearance
  appeared violated (seeds 10422, 10593, 10734, 10761, 10977): near-vertex rows now switch on
  8 cm from the clearance, each with its own height's room, and a row that approaches faster
  than its room allows (a vertex that took over as the witness) keeps 0.8 of the excess for a
  cycle, within its room to the clearance itself (also 10033, 10110);
* a turning convex link brought a vertex far from the obstacle's supporting plane towards it
  faster than its own damper allowed, with no row until it entered the near-vertex band, its
  row then beyond what the joints could correct in a cycle (user-arm seed 74, PR2's upper arm
  rolling as the redundancy moved the elbow aside: 3 fallbacks, 64 off-axis cycles): the
  body's leading vertex now has a row once its own damper's slack is within the band and below
  the witness's.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pathlib import Path

from leadthrough.apps.campaign.draw import default_robots, model_for, random_scenario, robot_for, robot_spec
from leadthrough.motion.axis_speed_cap import AXIS_SPEED_SHARE, BRAKING_SHARE, AxisSpeedCap
from leadthrough.motion.task_target import TaskTarget
from leadthrough.scenario.runner import run_scenario
from leadthrough.scenario.schema import scenario_from_dict

DT = 0.004  # [s] the control period of _cap


def campaign_metrics(seed: int, robots: dict) -> dict:
    """metrics.json of the campaign's run ``seed`` (its robot checked against ``robots``)."""
    robot = robot_for(seed, default_robots())
    assert robot == robots[seed]
    return run_scenario(scenario_from_dict(random_scenario(seed, robot)), model=model_for(robot)).metrics

# campaign seeds (robots: every bundled arm, seed % 8) whose true tool left its axis by
# 0.11-0.16 mm with the old servo, their commanded tool staying on it
# (1028 ur3: 44 cycles then, 20 with 3 w^2 / 16 at 40 Hz, 0 with the 60 Hz servo)
LAG_SEEDS = {1006: "xarm7", 1028: "ur3", 1064: "kinova", 1070: "xarm7", 1078: "xarm7"}


@pytest.mark.parametrize("seed", sorted(LAG_SEEDS), ids=lambda s: f"{s}-{LAG_SEEDS[s]}")
def test_the_true_tool_stays_on_its_axis_while_an_axis_motion_slows(seed):
    metrics = campaign_metrics(seed, LAG_SEEDS)
    assert metrics["status"] == "ok"
    assert metrics["off_axis_cycles"] == 0


# 1000-run campaign (seed 10000) seeds whose true tool left its axis by 0.11-0.16 mm with a
# 40 Hz servo while the optimal QP kept the commanded tool within 2 um: the operator's hand,
# 20 N along the axis and 10 N across it, let go or built up within 80 ms and the joints gave
# way to the change by different amounts (a ramping disturbance leaves a joint 21 r / w^3
# behind); at 60 Hz that lag is 0.30 of it (before: 6, 18, 42, 19 off-axis cycles)
HAND_SEEDS = {10012: "ur3", 10268: "ur3", 10176: "kinova", 10360: "kinova"}


@pytest.mark.parametrize("seed", sorted(HAND_SEEDS), ids=lambda s: f"{s}-{HAND_SEEDS[s]}")
def test_the_true_tool_stays_on_its_axis_while_the_hand_lets_go(seed):
    metrics = campaign_metrics(seed, HAND_SEEDS)
    assert metrics["status"] == "ok"
    assert metrics["off_axis_cycles"] == 0
    assert metrics["qp_failures"] == 0  # the QP was optimal throughout: the lag was the servo's


# seeds whose tool left its axis through the cap's continuous braking curve (1017, 1023) or a
# dropped sample's zero-velocity hold (1081)
STOP_SEEDS = {1017: "panda", 1023: "z1", 1081: "panda"}


@pytest.mark.parametrize("seed", sorted(STOP_SEEDS), ids=lambda s: f"{s}-{STOP_SEEDS[s]}")
def test_an_axis_motion_that_must_stop_stops_on_its_axis(seed):
    metrics = campaign_metrics(seed, STOP_SEEDS)
    assert metrics["status"] == "ok"
    assert metrics["off_axis_cycles"] == 0
    assert metrics["collisions"] == 0 and metrics["joint_limit_violations"] == 0


def _cap(cls, qdd_max, q, q_max, deceleration):
    """The cap for two joints that both move at 1 rad/s per m/s of the axis (w = J^+ e_x = (1, 1))."""
    cap = cls([-10.0, -10.0], q_max, [5.0, 5.0], qdd_max, 0.004)
    J = np.zeros((6, 2))
    J[0] = 0.5
    task = TaskTarget(gamma=np.array([1.0, 0, 0, 0, 0, 0]), sigma_dot=0.1, sigma_dot_ref=0.1)
    return cap.update(J, np.asarray(q, dtype=float), task, deceleration)


@pytest.mark.parametrize("backend", ["python", "native"])
def test_the_axis_brakes_only_as_hard_as_its_slowest_joint_can_follow(backend):
    cls = AxisSpeedCap
    if backend == "native":
        from leadthrough.motion.native import NativeAxisSpeedCap as cls
    q, q_max, room = [0.0, 0.0], [10.0, 0.05], 0.05  # joint 2 heads for its limit, 0.05 rad away
    deceleration = 1.25  # [m/s^2] the most the cap may ask the axis to brake
    # joint 1 may use half of its 2 rad/s^2: the axis (|w_1| = 1) brakes at 1 m/s^2, not 1.25,
    # so joint 2 slows at |w_2| 1 m/s^2 = 1 rad/s^2 and stops in its room, less twice (26c)'s
    # worst-case step dt^2/2 qdd_max, from v with v^2 / 2 + dt v = that room
    # (rel 1e-8: the cap regularises J J^T by 1e-10)
    axis = min(BRAKING_SHARE * deceleration, AXIS_SPEED_SHARE * 2.0 / 1.0)
    assert axis == 1.0
    assert _cap(cls, [2.0, 15.0], q, q_max, deceleration) == pytest.approx(
        _stopping_speed(axis, room - DT * DT * 15.0), rel=1e-8)
    # with joint 1 as quick as joint 2 the stop is planned at BRAKING_SHARE of the deceleration
    # asked (the rest lets an axis above the falling curve catch up)
    assert _cap(cls, [15.0, 15.0], q, q_max, deceleration) == pytest.approx(
        _stopping_speed(BRAKING_SHARE * deceleration, room - DT * DT * 15.0), rel=1e-8)


def _stopping_speed(a, room):
    """[rad/s] the v with v^2 / (2 a) + dt v = room: braking at a [rad/s^2] after one more step."""
    return math.sqrt(a * a * DT * DT + 2.0 * a * room) - a * DT


@pytest.mark.parametrize("backend", ["python", "native"])
def test_a_joint_that_follows_the_cap_keeps_its_braking_room(backend):
    """Seeds 1017 (Panda joint 4) and 1023 (z1 joint 4): the continuous sqrt(2 a room) let a
    joint arrive where the joint bounds (26c) demanded full braking in one step. A joint moving
    at the cap and braking at its share from there never needs (26c)'s braking bound."""
    cls = AxisSpeedCap
    if backend == "native":
        from leadthrough.motion.native import NativeAxisSpeedCap as cls
    from leadthrough.motion.joint_bounds import JointAccelerationBounds

    qdd_max, q_max, deceleration = [15.0, 15.0], [10.0, 0.002], 1.25
    bounds = JointAccelerationBounds([-10.0, -10.0], q_max, [5.0, 5.0], qdd_max, DT, position_margin=0.0)
    q, v = 0.0, math.inf
    for _ in range(400):  # joint 2 runs at the cap until it is at rest
        v = min(v, _cap(cls, qdd_max, [q, q], q_max, deceleration))
        lo, hi = bounds.update(np.array([q, q]), np.array([v, v]))
        assert hi[1] > 0.0 or v == 0.0  # (26c) still lets it go on (no forced braking)
        v_next = max(0.0, v - deceleration * DT)
        q += DT * 0.5 * (v + v_next)
        v = v_next
    assert q < q_max[1]


def test_a_shoulder_slower_than_its_wrist_stops_the_axis_on_its_axis():
    """Seed 1074 (TALOS arm, no obstacles): the relaxed QP ran 77 cycles and the commanded tool
    (the forward kinematics of q_ref) left its axis by 2.2 mm."""
    seed = 1074
    robot = robot_for(seed, default_robots())
    model = model_for(robot)
    result = run_scenario(scenario_from_dict(random_scenario(seed, robot)), model=model)
    log = result.log
    assert result.metrics["qp_failures"] <= 2
    k = log.count
    state = log.state[:k]
    starts = np.flatnonzero((state >= 2) & (np.concatenate(([-1], state[:-1])) != state))
    worst = 0.0
    for a in starts:
        run = np.flatnonzero(state[a:] != state[a])
        b = a + (int(run[0]) if run.size else k - a)
        offset = int(state[a]) - 2
        if offset >= 3:
            continue
        e = np.eye(3)[offset]
        p = np.array([model.tcp_pose(log.q_ref[i]).position for i in range(a, b)])
        d = p - p[0]
        worst = max(worst, float(np.linalg.norm(d - np.outer(d @ e, e), axis=1).max()))
    assert worst < 1e-4  # [m] (was 2.2e-3)


# 1000-run campaign (seed 10000) seeds whose commanded tool left its axis through the relaxed QP:
# the axis met the joint cap's curve while it fell faster than the deceleration the QP lets the
# cap ask and fell behind until the joint bound (26c) of z1 joint 4 forced full braking (before:
# 10463 28 off-axis cycles, 10839 23)
BRAKE_SEEDS = {10463: "z1", 10839: "z1"}


@pytest.mark.parametrize("seed", sorted(BRAKE_SEEDS), ids=lambda s: f"{s}-{BRAKE_SEEDS[s]}")
def test_the_axis_brakes_before_a_joint_bound_must(seed):
    assert_on_axis_and_safe(campaign_metrics(seed, BRAKE_SEEDS), qp_failures=0)


def assert_on_axis_and_safe(metrics: dict, qp_failures: int) -> None:
    assert metrics["status"] == "ok"
    assert metrics["off_axis_cycles"] == 0
    assert metrics["qp_failures"] <= qp_failures
    assert metrics["collisions"] == 0 and metrics["joint_limit_violations"] == 0


# 1000-run campaign (seed 10000) seeds whose commanded tool left its axis where an obstacle row
# with room (>= ROW_ROOM) tightened within a cycle: the row's approach per unit axis speed c w
# rose by 16 % in one cycle as a witness point switched (10957 ur5, no null space) or the
# null space already held the row at full speed (10614 xarm7); the cap now looks at every row
# the joint motion would make bind below it (before: 12 and 28 off-axis cycles; 10957 keeps
# the one relaxed cycle it had, with no off-axis cycle)
ROW_SEEDS = {10614: "xarm7", 10957: "ur5"}


@pytest.mark.parametrize("seed", sorted(ROW_SEEDS), ids=lambda s: f"{s}-{ROW_SEEDS[s]}")
def test_the_axis_slows_before_a_row_with_room_binds(seed):
    assert_on_axis_and_safe(campaign_metrics(seed, ROW_SEEDS), qp_failures=1)


def _row_cap(cls, c, room):
    """Three joints, the axis moving joints 1 and 2 alike (J x = q1 + q2: w = (0.5, 0.5, 0)),
    one obstacle row ``c qd <= room`` (A = dt c)."""
    cap = cls([-10.0] * 3, [10.0] * 3, [5.0] * 3, [50.0] * 3, DT)
    J = np.zeros((6, 3))
    J[0, :2] = 1.0
    task = TaskTarget(gamma=np.array([1.0, 0, 0, 0, 0, 0]), sigma_dot=0.1, sigma_dot_ref=0.1)
    A = np.ascontiguousarray(DT * np.asarray(c, dtype=float)[None, :])
    return cap.update(J, np.zeros(3), task, 1.25, A, np.array([room]))


@pytest.mark.parametrize("backend", ["python", "native"])
def test_a_row_the_null_space_holds_caps_the_axis_at_the_holding_speed(backend):
    """A row on joint 1 alone (c = (1, 0, 0), c w = 0.5): the null space (1, -1, 0) holds it at
    its damper's speed, qd = (room, sd - room, 0), so joint 2 reaches its velocity share
    (2.5 rad/s) at sd = 2.5 + room; w alone would bind at room / 0.5, and the joints' cap of w
    is 2.5 / 0.5 = 5 m/s. A row the null space cannot touch (c = (1, 1, 0), c w = 1) caps the
    axis at ROW_SHARE of its binding speed."""
    from leadthrough.motion.axis_speed_cap import ROW_SHARE
    cls = AxisSpeedCap
    if backend == "native":
        from leadthrough.motion.native import NativeAxisSpeedCap as cls
    room = 0.01
    assert _row_cap(cls, [1.0, 0.0, 0.0], room) == pytest.approx(AXIS_SPEED_SHARE * 5.0 + room, rel=1e-8)
    assert _row_cap(cls, [1.0, 1.0, 0.0], room) == pytest.approx(ROW_SHARE * room / 1.0, rel=1e-8)
    assert _row_cap(cls, [-1.0, 0.0, 0.0], room) == pytest.approx(AXIS_SPEED_SHARE * 5.0 / 0.5, rel=1e-8)


# 1000-run campaign (seed 10000) seeds whose commanded tool left its axis where a capsule
# segment lay parallel to a box edge (10726 xarm7, link 6: its witness slid from one end to the
# other within five cycles while the null space whirled at 0.8 rad/s to hold it, and the
# row's right side fell by 1.2 mm in a cycle) or face (10137 panda, link 7: the witness jumped
# from s = 1 to s = 0, the right side fell by 7.6 mm): no row bounded the other end. The
# capsule damper now has a row at each segment end (before: 220 and 31 off-axis cycles, 77 and
# 1 QP fallbacks). 10107 ur10 (0 before) went to 15 off-axis cycles when the end rows were
# added only for pairs within SUPPORT_ROOM of the clearance: an end row appeared violated.
END_SEEDS = {10107: "ur10", 10137: "panda", 10726: "xarm7"}


@pytest.mark.parametrize("seed", sorted(END_SEEDS), ids=lambda s: f"{s}-{END_SEEDS[s]}")
def test_a_segment_parallel_to_an_obstacle_keeps_the_tool_on_its_axis(seed):
    assert_on_axis_and_safe(campaign_metrics(seed, END_SEEDS), qp_failures=0)


# 1000-run campaign (seed 10000) seeds whose axis could not brake as fast as the share of a row
# with room fell (ROW_SHARE sd / T_s): 10074 TALOS arm, its shoulder (2 rad/s^2, 3.4 rad per m
# of axis) let the axis brake at 0.6 m/s^2 while a row 4.4 cm away fell at 0.94 m/s^2 (before:
# 101 off-axis cycles, 67 QP fallbacks); 10217 panda (46, 25) went to 0 with the same braking curve
BRAKE_ROW_SEEDS = {10074: "talos_arm", 10217: "panda"}


@pytest.mark.parametrize("seed", sorted(BRAKE_ROW_SEEDS), ids=lambda s: f"{s}-{BRAKE_ROW_SEEDS[s]}")
def test_the_axis_brakes_as_fast_as_a_row_with_room_shrinks(seed):
    assert_on_axis_and_safe(campaign_metrics(seed, BRAKE_ROW_SEEDS), qp_failures=0)


# 1000-run campaign (seed 10000, convex link geometry) seeds whose near-vertex rows jumped: a
# curved hull (the Panda's link 3, the xArm7's link 4) had vertices between the witness and the
# kept extremes lower than the chords, so with each vertex row's own height their approach was
# bounded by no row; the witness or an extreme jumped to one and its row's right side fell by
# 2.4-2.6 mm in one cycle (10761 panda: braking, then 64 relaxed cycles, 57 off-axis; 10422
# xarm7: 40 off-axis, 1 fallback). The others had vertex rows switched on 1 cm from the
# clearance already violated (10734 xarm7: 73 off-axis, 3 fallbacks; 10977 panda: 35, 2; 10593
# panda: 27, 1). Now they switch on 8 cm from the clearance, and a row that approaches faster
# than its room allows keeps 0.8 of the excess for a cycle (within its room to the clearance).
# And the 300-run campaign's seeds that lowered vertex-row rooms (off-axis 7) broke: an extreme
# of the near-vertex rows replaced by a vertex outside the last rows' hull, approaching faster
# than its row's room allowed (10033 panda, link 2: 0 -> 15 off-axis cycles, 2 relaxed; 10110
# xarm7: 0 -> 5 relaxed); a row keeps TAKEOVER_HOLD of its excess for a cycle.
VERTEX_SEEDS = {10033: "panda", 10110: "xarm7", 10422: "xarm7", 10593: "panda", 10734: "xarm7",
                10761: "panda", 10977: "panda"}


@pytest.mark.parametrize("seed", sorted(VERTEX_SEEDS), ids=lambda s: f"{s}-{VERTEX_SEEDS[s]}")
def test_a_curved_link_near_an_obstacle_keeps_the_tool_on_its_axis(seed):
    assert_on_axis_and_safe(campaign_metrics(seed, VERTEX_SEEDS), qp_failures=0)


# 120-run campaign on the user arms (seed 0, the robot files of tests/conftest.py's USER_ARMS,
# in that order): 74 pr2_left, Translate Z past a box. The redundancy moved the elbow aside by
# rolling the upper arm (joint 3 at 1.5 rad/s), which brought a vertex of its hull 2 cm off the
# box's supporting plane towards it at 0.24 m/s, its own damper violated by up to 2 cm with no
# row; it entered the 5 mm near-vertex band with its row at -12.8 mm, 64.8 mm from the box, a
# deceleration no joint could give in one cycle: braking, braking, relaxed (before: 64 off-axis
# cycles, 3 fallbacks, both back ends). The body's leading vertex (the one whose own damper has
# the least slack, outside the band) now has a row once that slack is within the band and below
# the witness's; 74 keeps
# one relaxed cycle elsewhere (the axis cap at 3.89 s, 0 off-axis cycles).
USER_ARM_FILES = ("tiago_arm", "tiago_pro_left", "pr2_left", "g1_left", "centauro_left", "alex_left")
LEADING_VERTEX_SEEDS = {74: "pr2_left"}


@pytest.mark.parametrize("backend", ["python", "native"])
@pytest.mark.parametrize("seed", sorted(LEADING_VERTEX_SEEDS), ids=lambda s: f"{s}-{LEADING_VERTEX_SEEDS[s]}")
def test_a_turning_link_s_far_vertex_has_a_row_before_it_binds(seed, backend):
    files = Path(__file__).parent / "data" / "robots"
    robots = [robot_spec(str(files / f"{name}.toml")) for name in USER_ARM_FILES]
    robot = robot_for(seed, robots)
    assert Path(robot).stem == LEADING_VERTEX_SEEDS[seed]
    scenario = random_scenario(seed, robot)
    scenario["controller"]["backend"] = backend
    metrics = run_scenario(scenario_from_dict(scenario), model=model_for(robot)).metrics
    assert metrics["min_obstacle_distance"] >= metrics["clearance"] - 1e-3
    assert_on_axis_and_safe(metrics, qp_failures=1)
