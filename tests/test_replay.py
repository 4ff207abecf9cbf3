"""Teach and replay end to end: the bundled teach scenario guides the arm through four poses
around a pillar and stores them; the program replays on the simulated robot within 0.1 mm and
0.05 deg, keeps the clearance, breaches no limit and its joint moves take the time-optimal
time. Programs that would collide are refused before anything moves, naming the waypoint."""

import dataclasses
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from leadthrough.cli import main as cli_main
from leadthrough.errors import ConfigError, LeadThroughError
from leadthrough.motion import BoxObstacle, SafetyConfig
from leadthrough.scenario.replay_setup import default_replay_setup, replay_setup_from_scenario
from leadthrough.scenario.runner import run_scenario
from leadthrough.scenario.schema import load_scenario, scenario_from_dict
from leadthrough.apps.teach_commands import build_parser
from leadthrough.teach.program import Program, Waypoint, program_from_waypoints
from leadthrough.teach.replay import ReplayConfig, Replayer, ReplayRefused, ReplaySetup
from leadthrough.teach.rest_to_rest import rest_to_rest
from leadthrough.io.robot_files import robot_from_urdf

TEACH = Path(__file__).parent.parent / "scenarios" / "teach.toml"


@pytest.fixture(scope="module")
def taught(tmp_path_factory):
    """`leadthrough run scenarios/teach.toml`: the runner stores the poses and writes program.toml."""
    out = tmp_path_factory.mktemp("teach")
    assert cli_main(["run", str(TEACH), "--out", str(out), "--no-figures", "--quiet"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    return load_scenario(TEACH), metrics, metrics["events"], out / "program.toml"


def test_teach_stores_four_poses_and_waits_for_rest(taught):
    scenario, metrics, events, path = taught
    assert metrics["waypoints_stored"] == 4
    stores = [e for e in events if e["kind"] == "store"]
    assert [e["name"] for e in stores] == ["left", "front_left", "front_right", "right"]
    waiting = [e for e in events if e["kind"] == "store_waiting"]
    assert [e["name"] for e in waiting] == ["front_right"]  # pressed while the tool turned
    front_right = next(e for e in stores if e["name"] == "front_right")
    assert front_right["waited"] > 0.02 and front_right["t"] > waiting[0]["t"]
    assert not [e for e in events if e["kind"] == "store_missed"]
    program = Program.load(path)
    assert [w.motion for w in program.waypoints] == ["joint", "joint", "linear", "linear"]
    # four distinct poses around the pillar (it stands at x = 0.72, y = 0)
    p = np.array([w.position for w in program.waypoints])
    assert p[0, 1] > 0.2 and p[3, 1] < -0.2 and p[1, 1] > 0.05 and p[2, 1] < -0.05
    assert np.all(p[:, 0] < 0.6) and p[1, 2] < p[0, 2] - 0.05
    R1, R2 = program.waypoints[1].rotation, program.waypoints[2].rotation
    turned = np.degrees(np.linalg.norm(pin.log3(R2 @ R1.T)))
    assert turned > 5.0  # the tool was turned before front_right


def test_replay_bundled_teach_program(taught, tmp_path):
    """The must-show numbers, through the CLI (replay.json)."""
    scenario, _, _, path = taught
    args = build_parser().parse_args(["replay", str(path), "--scenario", str(TEACH), "--out", str(tmp_path)])
    assert args.func(args) == 0
    report = json.loads((tmp_path / "replay.json").read_text())
    assert report["status"] == "ok" and report["scenario"] == "teach"
    clearance = scenario.controller.safety.clearance
    for w in report["waypoints"]:
        assert w["reached"], w
        assert w["position_error"] <= 1e-4, w  # 0.1 mm
        assert w["orientation_error_deg"] <= 0.05, w
        if w["motion"] == "joint":
            assert w["speed_scale"] == 1.0  # not slowed down by the TCP speed limit
            assert w["time_optimal_bound"] > 0.5
            assert 1.0 - 1e-9 <= w["time_ratio"] <= 1.10, w
        else:
            assert w["planned_path_deviation"] <= 1e-4  # straight, within 0.1 mm
            assert w["linear_speed"] <= min(w["speed"], scenario.controller.motion.v_max)
    # the executed arm, measured twice: the plant's meshes and the controller's own capsules
    assert report["min_obstacle_distance"] >= clearance - 1e-3
    assert report["model_min_obstacle_distance"] >= clearance - 1e-3
    assert not report["breached"] and not any(report["limit_breaches"].values())
    assert report["tcp_speed_max"] <= scenario.controller.motion.v_max


def test_colliding_program_is_refused_naming_the_waypoint(taught, tmp_path):
    """left -> right directly swings the arm through the pillar: a joint move is refused with
    the distance on either link geometry. A straight move passes in front of the pillar: its
    path is refused with the capsules (they come within 38 mm) and planned with the convex
    bodies (the default: they stay ~83 mm away, the capsules' ~45 mm of extra size)."""
    scenario, _, _, path = taught
    program = Program.load(path)
    left, right = program.waypoints[0], program.waypoints[3]
    clearance = scenario.controller.safety.clearance
    for geometry in ("convex", "capsules"):
        safety = dataclasses.replace(scenario.controller.safety, link_geometry=geometry)
        setup = replay_setup_from_scenario(dataclasses.replace(
            scenario, controller=dataclasses.replace(scenario.controller, safety=safety)))
        replayer = Replayer(setup)
        for motion, speed in (("joint", 0.2), ("linear", 0.1)):
            bad = dataclasses.replace(program, waypoints=(left, dataclasses.replace(right, motion=motion, speed=speed)))
            if geometry == "convex" and motion == "linear":
                moves = replayer.plan(bad)
                assert moves[-1].waypoint.name == "right" and moves[-1].check.min_distance > clearance + 0.02
                continue
            with pytest.raises(ReplayRefused) as info:
                replayer.plan(bad)
            error = info.value
            assert error.index == 1 and error.waypoint.name == "right"
            assert error.details["distance"] < clearance
            assert "'right'" in str(error) and "waypoints[1]" in str(error) and "clearance" in str(error)
            assert ("capsule panda_link" in str(error)) == (geometry == "capsules")
            assert "\n" not in str(error)
            if motion == "joint" and geometry == "convex":  # the message docs/programs.md shows, verbatim
                docs = (TEACH.parents[1] / "docs" / "programs.md").read_text().splitlines()
                assert str(error) in [line for line in docs if line.startswith("replay refused")]
    # the CLI refuses the joint move too (exit via LeadThroughError) and says so in replay.json
    joint_right = dataclasses.replace(right, motion="joint", speed=0.2)
    bad_path = dataclasses.replace(program, waypoints=(left, joint_right)).save(tmp_path / "bad.toml")
    args = build_parser().parse_args(["replay", str(bad_path), "--scenario", str(TEACH)])
    with pytest.raises(LeadThroughError, match="right"):
        args.func(args)
    report = json.loads((tmp_path / "replay.json").read_text())
    assert report["status"] == "refused" and report["refused"]["name"] == "right"


def _waypoint(model, name, q, motion="joint", speed=None):
    pose = model.tcp_pose(np.asarray(q, dtype=float))
    return Waypoint.from_pose(name, motion, q, pose.position, pose.rotation, speed=speed)


def test_joint_moves_are_time_optimal_and_capped_by_tcp_speed(ur5):
    """Without a scenario (default limits, no obstacles), on a 6-joint arm: the ruckig bound
    saturates a joint limit; a fast joint move is slowed uniformly to keep v_max."""
    q0 = np.array(ur5.home)
    q1 = q0 + np.array([0.4, 0.1, -0.2, 0.1, 0.2, 0.3])
    slow = program_from_waypoints("ur", ur5, [_waypoint(ur5, "a", q1, speed=0.1),
                                              _waypoint(ur5, "b", q0, "linear", 0.2),
                                              _waypoint(ur5, "c", q1, speed=1.0)])
    setup = default_replay_setup("ur5", model=ur5)
    replayer = Replayer(setup)
    moves = replayer.plan(slow)
    a, b, c = moves
    # time-optimal: some joint reaches its scaled velocity or acceleration limit, none exceeds one
    f = 0.1
    velocity = np.abs(a.qd).max(axis=0) / (f * ur5.qd_max)
    acceleration = np.abs(a.qdd).max(axis=0) / (f * f * ur5.qdd_max)
    assert velocity.max() <= 1 + 1e-9 and acceleration.max() <= 1 + 1e-9
    assert max(velocity.max(), acceleration.max()) > 0.99
    assert a.speed_scale == 1.0 and a.duration == pytest.approx(a.bound)
    bound = rest_to_rest(q0, q1, f * ur5.qd_max, f * f * ur5.qdd_max, f ** 3 * ur5.qdd_max / 0.05).duration
    assert a.bound == pytest.approx(bound)
    assert c.speed_scale < 1.0 and c.check.tcp_speed_max <= setup.controller.motion.v_max
    assert c.duration > c.bound
    report = replayer.execute(slow, moves)
    assert report["all_reached"] and not report["breached"]
    assert report["tcp_speed_max"] <= setup.controller.motion.v_max
    rows = report["waypoints"]
    assert rows[0]["time_ratio"] <= 1.10 and rows[2]["time_ratio"] > 1.10  # capped: slower than the bound
    assert max(r["position_error"] for r in rows) < 1e-4
    assert rows[1]["planned_path_deviation"] < 1e-4


def test_refusals_and_mismatches(panda, ur5):
    setup = default_replay_setup("panda", model=panda)
    replayer = Replayer(setup)
    q = np.array(panda.home)
    outside = q.copy()
    outside[3] = 0.1  # beyond panda_joint4's upper limit (-0.07 rad)
    pose = panda.tcp_pose(outside)
    w = Waypoint.from_pose("bad", "joint", outside, pose.position, pose.rotation)
    with pytest.raises(ReplayRefused, match="panda_joint4 .* outside its limits"):
        replayer.plan(program_from_waypoints("p", panda, [_waypoint(panda, "ok", q), w]))
    # a waypoint whose pose is not the pose of its q (joint or linear: both are checked, as export does)
    w = _waypoint(panda, "moved", q)
    for motion in ("joint", "linear"):
        moved = dataclasses.replace(w, position=w.position + [0.01, 0.0, 0.0], motion=motion, speed=0.1)
        with pytest.raises(ReplayRefused, match=r"waypoint 'moved' \(waypoints\[0\].*10.000 mm / 0.0000 deg away"):
            replayer.plan(program_from_waypoints("p", panda, [moved]))
    # a program taught on another robot
    ur = program_from_waypoints("u", ur5, [_waypoint(ur5, "a", np.array(ur5.home))])
    with pytest.raises(ConfigError, match="robot.joints"):
        replayer.plan(ur)
    # an obstacle right where a straight move goes: refused before moving, with the distance
    boxed = ReplaySetup(model=panda, controller=setup.controller, plant=setup.plant,
                        obstacles=(BoxObstacle(center=[0.46, -0.15, 0.45], size=[0.1, 0.05, 0.1]),))
    q1 = q.copy()
    q1[0] = -0.6
    program = program_from_waypoints("p", panda, [_waypoint(panda, "far", q1, "linear", 0.1)])
    with pytest.raises(ReplayRefused, match=r"'far' \(waypoints\[0\], linear move\): the straight path "
                                            r"comes closer than the clearance"):
        Replayer(boxed).plan(program)


def test_replay_scenario_loader_skips_store_entries():
    scenario = load_scenario(TEACH)
    assert scenario.name == "teach" and len(scenario.obstacles) == 1
    assert ReplayConfig().position_tolerance == 1e-4


ROD_URDF = """<robot name="rod">
  <link name="base"/>
  <link name="rod">
    <inertial><origin xyz="0.25 0 0"/><mass value="0.5"/>
      <inertia ixx="1e-4" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0.25 0 0" rpy="0 1.5707963 0"/><geometry><cylinder radius="0.001" length="0.5"/></geometry></collision>
  </link>
  <link name="tip"/>
  <joint name="swing" type="revolute"><parent link="base"/><child link="rod"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="20" velocity="2"/></joint>
  <joint name="tool" type="fixed"><parent link="rod"/><child link="tip"/><origin xyz="0.5 0 0"/></joint>
</robot>
"""


def test_the_dense_check_catches_a_thin_rod_passing_through_a_thin_plate(tmp_path):
    """At 50 Hz a 2 mm rod's tip travels 5 mm per control step; a 1 mm plate standing between
    two control instants is not seen by a check of the control instants alone (both samples
    are clear), but the refined check finds the rod passing through it and refuses."""
    from leadthrough.controller import ControllerConfig
    from leadthrough.robot import RobotModel
    from leadthrough.sim import PlantConfig

    path = tmp_path / "rod.urdf"
    path.write_text(ROD_URDF)
    rod = robot_from_urdf(path, tcp="tip", acceleration_limits=10.0)
    cfg = ControllerConfig(rate_hz=50, safety=SafetyConfig(clearance=0.0005))
    free = ReplaySetup(model=rod, controller=cfg, plant=PlantConfig(), start=np.zeros(1))
    program = program_from_waypoints("p", rod, [_waypoint(rod, "swing", np.array([0.5]), speed=1.0)])
    move = Replayer(free).plan(program)[0]
    angles = move.q[:, 0]
    k = int(np.argmax(np.diff(angles)))
    radius = 0.49  # [m] where the plate stands on the rod's sweep
    assert radius * (angles[k + 1] - angles[k]) > 0.0045  # ~5 mm between control instants
    middle = 0.5 * (angles[k] + angles[k + 1])
    plate = BoxObstacle(center=[radius * np.cos(middle), radius * np.sin(middle), 0.0], size=[0.002, 0.001, 0.002],
                        rotation=[0.0, 0.0, middle])  # 1 mm thick along the sweep
    blocked = ReplaySetup(model=rod, controller=cfg, plant=PlantConfig(), obstacles=(plate,), start=np.zeros(1))
    coarse = Replayer(blocked, ReplayConfig(check_resolution=10.0)).plan(program)[0]  # the instants only
    assert coarse.check.min_distance > cfg.safety.clearance  # both neighbouring samples are clear
    with pytest.raises(ReplayRefused, match=r"'swing'.*would penetrate"):
        Replayer(blocked).plan(program)


def test_replay_follows_the_straight_move_the_controller_just_drove_near_the_reach(ur5):
    """The case of issue 19: a UR5 pushed ~0.25 m along +x towards the edge of its reach (the
    elbow nearly straight) stores its start and end; the straight move between them needs
    more joint acceleration than the limits allow at the program's time law, so replay plans
    it with a gentler one (and says so) instead of refusing what the same controller drove."""
    scenario = scenario_from_dict({
        "name": "ur5push", "duration": 4.0, "robot": {"model": "ur5"}, "controller": {"friction": "nominal"},
        "operator": [{"from": 0.5, "to": 2.0, "force": [15.0, 0.0, 0.0]}],
        "store": [{"at": 0.2, "name": "start"}, {"at": 3.5, "name": "finish", "motion": "linear"}]})
    result = run_scenario(scenario, model=ur5)
    program = result.program
    assert [w.name for w in program.waypoints] == ["start", "finish"]
    travel = program.waypoints[1].position - program.waypoints[0].position
    assert travel[0] > 0.2 and np.abs(travel[1:]).max() < 1e-3
    replayer = Replayer(replay_setup_from_scenario(scenario, model=ur5))
    moves = replayer.plan(program)
    assert 0.0 < moves[1].time_law_scale < 1.0
    assert moves[1].check.path_deviation < 1e-4
    report = replayer.execute(program, moves)
    assert report["status"] == "ok" and report["all_reached"]
    row = report["waypoints"][1]
    assert row["time_law_scale"] == moves[1].time_law_scale and row["position_error"] < 1e-4
    assert not report["breached"]


def test_the_dense_check_measures_the_controllers_link_geometry(panda):
    """A convex-geometry controller keeps its convex bodies at the clearance, so it guides the
    arm closer than its capsules would allow; the check measures the same bodies (a capsule
    check refused every move from there: the pendant's replay beside its box)."""
    import pinocchio as pin

    from leadthrough.motion.distances import DistanceQuery

    setup = default_replay_setup("panda", model=panda)
    q = np.array(panda.home)
    box = BoxObstacle(center=[0.22, -0.21, 0.64], size=[0.2, 0.1, 0.3])  # the pendant's box
    data = panda.pin_model.createData()
    pin.forwardKinematics(panda.pin_model, data, q)
    capsule = float(DistanceQuery(panda, [box], witnesses=False).compute(panda.capsule_segments(q)).distance.min())
    convex = float(DistanceQuery(panda, [box], witnesses=False, geometry="convex")
                   .compute_from_kinematics(data).distance.min())
    assert convex > capsule + 0.01  # capsules enclose the links' hulls
    q1 = q.copy()
    q1[6] += 0.05  # a small wrist turn: the elbow stays where it is
    program = program_from_waypoints("p", panda, [_waypoint(panda, "turn", q1)])

    def with_geometry(geometry, clearance):
        safety = dataclasses.replace(setup.controller.safety, link_geometry=geometry, clearance=clearance)
        return ReplaySetup(model=panda, controller=dataclasses.replace(setup.controller, safety=safety),
                           plant=setup.plant, obstacles=(box,), start=q)

    between = 0.5 * (capsule + convex)
    move = Replayer(with_geometry("convex", between)).plan(program)[0]
    assert move.check.min_distance == pytest.approx(convex, abs=2e-3)
    assert move.check.min_distance <= convex + 1e-9  # the start pose is a sample
    with pytest.raises(ReplayRefused, match=r"'turn'.*capsule panda_link\d would come within"):
        Replayer(with_geometry("capsules", between)).plan(program)
    with pytest.raises(ReplayRefused, match=r"'turn'.*convex body of panda_link\d would come within"):
        Replayer(with_geometry("convex", convex + 0.01)).plan(program)


def test_the_convex_check_takes_the_joint_coordinates_of_any_arm(my_arm):
    """An arm with a continuous joint (Pinocchio's configuration is longer than q): the convex
    check measures the bodies at q, the distance coal gives at the start pose."""
    import pinocchio as pin

    from leadthrough.controller import ControllerConfig
    from leadthrough.motion.distances import DistanceQuery
    from leadthrough.sim import PlantConfig

    assert my_arm.pin_model.nq > my_arm.n
    q = np.zeros(my_arm.n)
    data = my_arm.new_data()
    pin.forwardKinematics(my_arm.pin_model, data, my_arm.configuration(q))
    tcp = my_arm.tcp_pose(q).position
    box = BoxObstacle(center=tcp + [0.0, 0.0, 0.2], size=[0.05, 0.05, 0.05])  # above the upright arm
    convex = float(DistanceQuery(my_arm, [box], witnesses=False, geometry="convex")
                   .compute_from_kinematics(data).distance.min())
    cfg = ControllerConfig(safety=SafetyConfig(clearance=0.5 * convex, link_geometry="convex"))
    setup = ReplaySetup(model=my_arm, controller=cfg, plant=PlantConfig(), obstacles=(box,), start=q)
    q1 = q.copy()
    q1[0] += 0.05  # the continuous joint turns the arm about its axis: the distance stays
    move = Replayer(setup).plan(program_from_waypoints("p", my_arm, [_waypoint(my_arm, "turn", q1)]))[0]
    assert move.check.min_distance <= convex + 1e-9  # the start pose is a sample
    assert move.check.min_distance == pytest.approx(convex, abs=2e-3)
