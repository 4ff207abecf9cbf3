"""Hostile input, table-driven: every command and file type, one case per row.

Each case writes its files into a fresh directory, runs one command and asserts what a user
sees: the exit code (2 for anything the user caused), nothing on stdout, exactly one line on
stderr (``leadthrough COMMAND: error: ...``) naming the key or flag, and never a traceback.
Most cases run ``leadthrough.cli.main`` in-process with fd-level capture (C++ output would be
seen); those where C++ libraries print on the process's stderr (urdfdom on a broken URDF,
MuJoCo) also run in a fresh interpreter. A command added later (``drive``) adds its rows to
:data:`CASES` with its own builder below.
"""

from __future__ import annotations

import copy
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from cli_harness import assert_one_line, run_inprocess, run_subprocess
from leadthrough.io.robot_files import load_robot
from leadthrough.teach.program import Waypoint, program_from_waypoints

ROOT = Path(__file__).parents[1]
TEACH = ROOT / "scenarios" / "teach.toml"
MY_ARM = ROOT / "tests" / "data" / "my_arm_description" / "urdf" / "my_arm.urdf"


@dataclass
class Case:
    """``argv`` (``{tmp}`` is the case's directory) after writing ``files`` (name -> text or
    bytes) there; the one stderr line must match ``pattern``. ``fresh``: also run it in a new
    interpreter (C++ libraries write to the real stderr)."""

    id: str
    argv: list[str]
    pattern: str
    files: dict = field(default_factory=dict)
    code: int = 2
    fresh: bool = False

    @property
    def command(self) -> str:
        return self.argv[0] if self.argv and not self.argv[0].startswith("-") and self.argv[0] in COMMANDS else ""


COMMANDS = ("run", "identify", "export", "replay", "campaign", "demo", "drive")
CASES: list[Case] = []


def case(id, argv, pattern, files=None, code=2, fresh=False):
    CASES.append(Case(id, list(argv), pattern, dict(files or {}), code, fresh))


# -- scenario files (``leadthrough run``) ---------------------------------------------------
BASE = {"name": "bad", "duration": 0.2, "controller": {"friction": "nominal"}}


def scenario(**changes) -> str:
    """The base scenario with ``changes``: ``section={...}`` merges into a table; a value of
    None removes the key; other keys replace top-level values."""
    data = copy.deepcopy(BASE)
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(data.get(key), dict):
            for k, v in value.items():
                if v is None:
                    data[key].pop(k, None)
                else:
                    data[key][k] = v
        elif value is None:
            data.pop(key, None)
        else:
            data[key] = value
    return tomli_w.dumps(data)


def run_case(id, pattern, text=None, files=None, extra=(), **changes):
    files = dict(files or {})
    files["s.toml"] = text if text is not None else scenario(**changes)
    case(f"run-{id}", ["run", "{tmp}/s.toml", "--out", "{tmp}/out", "--no-figures", "--quiet", *extra],
         pattern, files)


# top level and the file itself
run_case("unknown-top-key", r"durration = 3: unknown key", durration=3)
run_case("name-missing", r"name = None: is required", name=None)
run_case("name-empty", r"name = '': must be a non-empty string", name="")
run_case("name-number", r"name = 3: must be a string", name=3)
run_case("duration-missing", r"duration = None: is required", duration=None)
run_case("duration-zero", r"duration = 0: must be in \(0, 3600\] s", duration=0)
run_case("duration-negative", r"duration = -1: must be in \(0, 3600\] s", duration=-1)
run_case("duration-huge", r"duration = 1000000000.0: must be in \(0, 3600\] s", duration=1e9)
run_case("duration-string", r"duration = '1': must be a number, not a string", duration="1")
run_case("duration-bool", r"duration = True: must be a number, not a boolean", duration=True)
run_case("duration-inf", r"duration = inf: must be finite", text='name = "x"\nduration = inf\n')
run_case("duration-nan", r"duration = nan: must be finite", text='name = "x"\nduration = nan\n')
run_case("duration-cycles", r"duration = 3600: is 7200000 control cycles at controller.rate_hz = 2000; at most 1000000",
         duration=3600, controller={"rate_hz": 2000}, plant={"rate_hz": 2000})
run_case("too-many-obstacles", r"obstacles = '\[101 tables\]': at most 100 \[\[obstacles\]\] tables",
         obstacles=[{"point": [1.0, 1.0, 1.0]}] * 101)
run_case("too-many-vertices", r"obstacles\[0\].vertices = '\[2000 points\]': at most 1000 points",
         obstacles=[{"vertices": [[1.0, 1.0, 1.0 + 1e-4 * i] for i in range(2000)]}])
run_case("robot-not-table", r"robot = 'panda': must be a table \(\[robot\] with keys among 'model', 'urdf', 'tcp', "
         r"'locked_joints', 'q0', 'driver', 'host', 'port', 'torque_signals' or 'torque_scale'\), not a string",
         robot="panda")
run_case("controller-not-table", r"controller = 3: must be a table \(\[controller\] with keys among .*'backend'.*\), not a number",
         controller=3)
run_case("operator-table", r"operator = .*must be an array of tables", operator={"from": 0.1})
run_case("not-toml", r"scenario file '.*s.toml' is not valid TOML", text="name = \n")
run_case("not-utf8", r"scenario file '.*s.toml' is not UTF-8 text: invalid start byte at byte 8", text=b"name = \"\xff\xfe\"\n")
run_case("empty-file", r"name = None: is required", text="")
case("run-scenario-missing", ["run", "{tmp}/none.toml", "--out", "{tmp}/out"],
     r"scenario file '.*none.toml' does not exist")
case("run-scenario-directory", ["run", "{tmp}", "--out", "{tmp}/out"], r"scenario file '.*' is a directory")

# [robot]
run_case("robot-unknown-key", r"robot.modle = 'panda': unknown key", robot={"modle": "panda"})
run_case("robot-unknown-model", r"unknown robot 'kuka'", robot={"model": "kuka"})
run_case("robot-model-number", r"robot.model = 3: must be a string", robot={"model": 3})
run_case("robot-file-missing", r"robot file '.*arm.toml' does not exist", robot={"model": "arm.toml"})
run_case("robot-file-directory", r"robot file '.*' is a directory", robot={"model": "sub.toml"},
         files={"sub.toml/x": ""})
run_case("robot-model-and-urdf", r"robot.urdf = 'x.urdf': give either robot.model or robot.urdf",
         robot={"model": "panda", "urdf": "x.urdf"})
run_case("robot-urdf-no-tcp", r"robot.tcp = None: is required with robot.urdf", robot={"urdf": "x.urdf"})
run_case("robot-tcp-no-urdf", r"robot.tcp = 'tool0': is only allowed with robot.urdf", robot={"tcp": "tool0"})
run_case("robot-locked-bundled", r"robot.locked_joints = \['panda_joint7'\]: is only allowed with robot.urdf",
         robot={"locked_joints": ["panda_joint7"]})
run_case("robot-locked-not-names", r"robot.locked_joints = 'j1': must be a list of strings",
         robot={"locked_joints": "j1"})
run_case("robot-q0-count", r"robot.q0 = \[0.0, 0.0\]: must have 7 entries", robot={"q0": [0.0, 0.0]})
run_case("robot-q0-outside", r"robot.q0 = .*joint panda_joint4 = 0 rad is outside",
         robot={"q0": [0.0, 0.0, 0.0, 0.0, 0.0, 1.9, 0.0]})
run_case("robot-q0-strings", r"robot.q0 = .*must be a list of numbers", robot={"q0": ["0"] * 7})
run_case("robot-q0-huge", r"robot.q0 = .*every entry must be in \[-100, 100\] rad", robot={"q0": [1e9] * 7})
run_case("robot-urdf-missing", r"URDF file '.*nope.urdf' does not exist", robot={"urdf": "nope.urdf", "tcp": "tool"})
run_case("robot-urdf-directory", r"URDF file '.*' is a directory", robot={"urdf": "d.urdf", "tcp": "tool"},
         files={"d.urdf/x": ""})
run_case("robot-urdf-not-xml", r"URDF file '.*a.urdf' is not valid XML", robot={"urdf": "a.urdf", "tcp": "tool"},
         files={"a.urdf": "<robot name='x'><link></robot>"})
run_case("robot-urdf-no-joint", r"URDF a.urdf has no movable joint: an arm needs revolute, continuous or prismatic joints",
         robot={"urdf": "a.urdf", "tcp": "tool"}, files={"a.urdf": "<robot name='x'><link name='tool'/></robot>"})
run_case("robot-urdf-html", r"URDF file '.*a.urdf' is not a URDF: its root element is <html>",
         robot={"urdf": "a.urdf", "tcp": "tool"}, files={"a.urdf": "<html><body/></html>"})

# URDFs (a two-joint arm whose second link's inertial varies), through run and identify
LINK_INERTIAL = ('<inertial><origin xyz="0 0 0.1"/><mass value="0.5"/>'
                 '<inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.0005"/></inertial>')


def urdf(l2_inertial: str = LINK_INERTIAL, joint2: str = "revolute", child2: str = "l2") -> str:
    return f"""<robot name="mini">
  <link name="base"><inertial><mass value="2"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <collision><origin xyz="0 0 0.05"/><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.1"/>
    <axis xyz="0 0 1"/><limit lower="-2" upper="2" effort="20" velocity="2"/></joint>
  <link name="l1">{LINK_INERTIAL}<collision><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.03" length="0.2"/></geometry></collision></link>
  <joint name="j2" type="{joint2}"><parent link="l1"/><child link="{child2}"/><origin xyz="0 0 0.2"/>
    <axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="20" velocity="2"/></joint>
  <link name="l2">{l2_inertial}<collision><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.03" length="0.2"/></geometry></collision></link>
  <joint name="tool_joint" type="fixed"><parent link="l2"/><child link="tool"/><origin xyz="0 0 0.2"/></joint>
  <link name="tool"/>
</robot>
"""


ZERO = '<inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>'
BAD_URDFS = {
    "no-inertial": ("", r"link 'l2' of a.urdf is moved by joint 'j2' but has no <inertial>"),
    "zero-mass": (ZERO, r"link 'l2' of a.urdf is moved by joint 'j2' but has mass 0 kg"),
    "negative-mass": (LINK_INERTIAL.replace('value="0.5"', 'value="-1"'), r"link 'l2' of a.urdf has mass -1 kg"),
    "mass-text": (LINK_INERTIAL.replace('value="0.5"', 'value="heavy"'), r"link 'l2' of a.urdf: its <inertial> holds"),
    "triangle": (LINK_INERTIAL.replace('ixx="0.002"', 'ixx="0.1"'), r"link 'l2' of a.urdf has an inertia tensor"),
    "point-mass": (LINK_INERTIAL.replace('ixx="0.002"', 'ixx="0"').replace('iyy="0.002"', 'iyy="0"')
                   .replace('izz="0.0005"', 'izz="0"'), r"link 'l2' of a.urdf is moved by joint 'j2' but has mass 0.5 kg"),
}
for name, (inertial, pattern) in BAD_URDFS.items():
    run_case(f"urdf-{name}", pattern, robot={"urdf": "a.urdf", "tcp": "tool"}, files={"a.urdf": urdf(inertial)})
    case(f"identify-urdf-{name}", ["identify", "--urdf", "{tmp}/a.urdf", "--tcp", "tool", "--out", "{tmp}/o"],
         pattern.replace("of a.urdf", "of a.urdf"), {"a.urdf": urdf(inertial)})
# broken URDFs that urdfdom (C++) reports on stderr: one line of ours instead
URDFDOM = {
    "missing-child": (urdf(child2="nowhere"), r"is not a valid URDF: Failed to build tree: child link \[nowhere\]"),
    "unknown-joint-type": (urdf(joint2="weird"), r"is not a valid URDF: Joint \[j2\] has no known type \[weird\]"),
    "no-robot-name": ("<robot><link name='a'/></robot>", r"is not a valid URDF: No name given for the robot"),
}
for name, (text, pattern) in URDFDOM.items():
    run_case(f"urdfdom-{name}", pattern, robot={"urdf": "a.urdf", "tcp": "tool"}, files={"a.urdf": text})
    CASES[-1].fresh = True
    case(f"identify-urdfdom-{name}", ["identify", "--urdf", "{tmp}/a.urdf", "--tcp", "tool", "--out", "{tmp}/o"],
         pattern, {"a.urdf": text}, fresh=True)
MESH_URDF = urdf().replace('<cylinder radius="0.03" length="0.2"/></geometry></collision></link>\n  <joint name="tool_joint"',
                           '<mesh filename="bad.stl"/></geometry></collision></link>\n  <joint name="tool_joint"')
run_case("urdf-mesh-garbage", r"cannot load the collision geometry of a.urdf: Could not load resource .*bad.stl",
         robot={"urdf": "a.urdf", "tcp": "tool"}, files={"a.urdf": MESH_URDF, "bad.stl": "garbage, not a mesh"})
CASES[-1].fresh = True
run_case("urdf-mesh-missing", r"mesh 'bad.stl' of a.urdf not found at", robot={"urdf": "a.urdf", "tcp": "tool"},
         files={"a.urdf": MESH_URDF})
run_case("urdf-tcp-not-a-link", r"TCP frame 'flange' is not a link of a.urdf",
         robot={"urdf": "a.urdf", "tcp": "flange"}, files={"a.urdf": urdf()})
run_case("urdf-lock-unknown", r"locked joint 'j9' is not a movable joint of a.urdf",
         robot={"urdf": "a.urdf", "tcp": "tool", "locked_joints": ["j9"]}, files={"a.urdf": urdf()})

# robot files (robot.model = "arm.toml")
ROBOT_FILE = {"name": "arm", "urdf": str(MY_ARM), "tcp": "tool", "locked_joints": ["gripper_joint"]}


def robot_file(**changes) -> str:
    data = dict(ROBOT_FILE)
    for key, value in changes.items():
        if value is None:
            data.pop(key, None)
        else:
            data[key] = value
    return tomli_w.dumps(data)


ROBOT_FILE_CASES = {
    "unknown-key": (robot_file(payload=1.0), r"arm.toml: payload = 1.0: unknown key"),
    "no-urdf": (robot_file(urdf=None), r"arm.toml: urdf = None: is required"),
    "urdf-number": (robot_file(urdf=3), r"arm.toml: urdf = 3: must be a path"),
    "tcp-not-a-link": (robot_file(tcp="flange"), r"TCP frame 'flange' is not a link of my_arm.urdf"),
    "home-count": (robot_file(home=[0.0]), r"robot.home = \[0.0\]: must have 3 entries"),
    "armature-negative": (robot_file(armature=[-1.0, 0.0, 0.0]),
                          r"arm.toml: armature = \[-1.0, 0.0, 0.0\]: every entry must be in \[0, 100\] kg m\^2"),
    "velocity-zero": (robot_file(velocity_limits=[0.0, 1.0, 1.0]),
                      r"arm.toml: velocity_limits = .*every entry must be in \(0, 100\] rad/s"),
    "effort-huge": (robot_file(effort_limits=[1e9, 1.0, 1.0]), r"arm.toml: effort_limits = .*in \(0, 100000\] N m"),
    "acceleration-zero": (robot_file(acceleration_limits=0.0), r"arm.toml: acceleration_limits = 0.0: every entry"),
    "home-huge": (robot_file(home=[1e9, 0.0, 0.0]), r"arm.toml: home = .*every entry must be in \[-100, 100\] rad"),
    "home-outside-limits": (robot_file(home=[0.0, 2.5, 0.0]),
                            r"robot.home = \[0.0, 2.5, 0.0\]: joint j2 = 2.5 rad is outside \[-2, 2\]"),
    "capsule-far": (robot_file(capsules=[{"link": "link1", "a": [0, 0, 0], "b": [0, 0, 9.0], "radius": 0.1}]),
                    r"arm.toml: capsules\[0\].b = \[0, 0, 9.0\]: every coordinate must be in \[-5, 5\] m"),
    "capsule-radius": (robot_file(capsules=[{"link": "link1", "a": [0, 0, 0], "b": [0, 0, 0.2], "radius": 5.0}]),
                       r"arm.toml: capsules\[0\].radius = 5.0: must be in \(0, 1\]"),
    "friction-huge": (robot_file(friction={"viscous": [1e9, 0.0, 0.0], "static": [0.0, 0.0, 0.0]}),
                      r"arm.toml: friction.viscous = .*every entry must be in \[0, 10000\]"),
    "friction-negative": (robot_file(friction={"viscous": [-1.0, 0.0, 0.0], "static": [0.0, 0.0, 0.0]}),
                          r"arm.toml: friction.viscous = .*every entry must be >= 0"),
    "capsule-keys": (robot_file(capsules=[{"link": "link1", "a": [0, 0, 0]}]), r"arm.toml: capsules\[0\].b = None: is required"),
    "not-toml": ("name = [\n", r"robot file '.*arm.toml' is not valid TOML"),
}
for name, (text, pattern) in ROBOT_FILE_CASES.items():
    run_case(f"robot-file-{name}", pattern, robot={"model": "arm.toml"}, files={"arm.toml": text})
# a valid arm of 3 joints: it loads, and the controller refuses it (the tool's pose has 6 coordinates)
TOO_FEW_JOINTS = (r"robot 'arm' has 3 joints \(j1, j2, j3\): lead-through moves the tool along one Cartesian axis "
                  r"while it holds the other five coordinates of its pose, which needs at least 6 joints$")
run_case("robot-file-too-few-joints", TOO_FEW_JOINTS, robot={"model": "arm.toml"}, files={"arm.toml": robot_file()})
case("campaign-robot-too-few-joints", ["campaign", "--robot", "{tmp}/arm.toml", "--runs", "1", "--out", "{tmp}/c"],
     TOO_FEW_JOINTS, {"arm.toml": robot_file()})

# [plant]
for key, value, pattern in [
    ("rate_hz", 50, r"plant.rate_hz = 50: must be in \[100, 20000\] Hz"),
    ("rate_hz", 1e6, r"plant.rate_hz = 1000000.0: must be in \[100, 20000\] Hz"),
    ("rate_hz", "fast", r"plant.rate_hz = 'fast': must be a number, not a string"),
    ("inertia_error", 0.9, r"plant.inertia_error = 0.9: must be in \[0, 0.5\]"),
    ("inertia_error", -0.1, r"plant.inertia_error = -0.1: must be in \[0, 0.5\]"),
    ("viscous", -1.0, r"plant.viscous = -1.0: every entry must be in \[0, 100\] N m s/rad"),
    ("viscous", 1e6, r"plant.viscous = 1000000.0: every entry must be in \[0, 100\] N m s/rad"),
    ("viscous", [0.5, 0.5], r"plant.viscous = \[0.5, 0.5\]: must have 7 entries \(one per joint\) or one"),
    ("viscous", "high", r"plant.viscous = 'high': must be a list of numbers"),
    ("static", [1e3] * 7, r"plant.static = .*every entry must be in \[0, 100\] N m"),
    ("torque_noise", 100.0, r"plant.torque_noise = 100.0: must be in \[0, 10\] N m"),
    ("torque_noise", -0.1, r"plant.torque_noise = -0.1: must be in \[0, 10\] N m"),
    ("seed", -1, r"plant.seed = -1: must be an integer >= 0"),
    ("seed", 1.5, r"plant.seed = 1.5: must be an integer, not a number"),
    ("encoder_noise", 1.0, r"plant.encoder_noise = 1.0: must be in \[0, 0.01\] rad"),
    ("velocity_noise", 5.0, r"plant.velocity_noise = 5.0: must be in \[0, 1\] rad/s"),
    ("servo_bandwidth_hz", 0.0, r"plant.servo_bandwidth_hz = 0.0: must be in \[1, 1000\] Hz"),
    ("servo_bandwidth_hz", 1e6, r"plant.servo_bandwidth_hz = 1000000.0: must be in \[1, 1000\] Hz"),
    ("servo_bandwidth_hz", 400.0, r"plant.servo_bandwidth_hz = 400.0: must be <= rate_hz / 10 = 100"),
    ("damping", 1.0, r"plant.damping = 1.0: unknown key"),
]:
    run_case(f"plant-{key}-{value}", pattern, plant={key: value})

# [controller]: every numeric key above and below its range, and of the wrong type
from leadthrough.scenario.controller_keys import RANGES  # noqa: E402

for key, (lo, hi, lo_open, unit) in RANGES.items():
    integer = isinstance(lo, int) and isinstance(hi, int)
    high = hi * 10 if integer else hi * 10.0 + 1.0
    if key == "rate_hz":
        high = 20000.0
    run_case(f"controller-{key}-high", rf"controller\.{key} = .*must be", controller={key: high})
    run_case(f"controller-{key}-type", rf"controller\.{key} = 'x': must be an? (number|integer), not a string",
             controller={key: "x"})
for key in ("buffer", "maj_set", "maj_reset"):
    run_case(f"controller-{key}-float", rf"controller\.{key} = 5.0: must be an integer, not a number",
             controller={key: 5.0})
for id, keys, pattern in [
    ("buffer-1e10", {"buffer": 10_000_000_000}, r"controller.buffer = 10000000000: must be an integer in \[1, 5000\]"),
    ("maj-set-above-buffer", {"buffer": 20, "maj_set": 25}, r"controller.maj_set = 25: must be <= buffer \(20\)"),
    ("maj-reset-above-set", {"maj_reset": 30}, r"controller.maj_reset = 30: must be < maj_set \(25\)"),
    ("v-max-negative", {"v_max": -0.1}, r"controller.v_max = -0.1: must be in \(0, 2\] m/s"),
    ("w-max-zero", {"w_max_deg": 0}, r"controller.w_max_deg = 0: must be in \(0, 720\] deg/s"),
    ("admittance-mass-small", {"admittance_mass": 0.2},
     r"controller.admittance_mass = 0.2: must be > dt \* admittance_damping = 0.24"),
    ("clik-kp-rate", {"clik_kp": 20000}, r"controller.clik_kp = 20000: must be < 0.25 / dt\^2 = 15625"),
    ("clik-kd-rate", {"clik_kd": 300}, r"controller.clik_kd = 300: must be < 1 / dt = 250"),
    ("activation-below-clearance", {"activation_distance": 0.05},
     r"controller.activation_distance = 0.05: must be > clearance \+ margin \(0.054 m: 0.05 m \+ one step at 1 m/s\)"),
    ("collision-force-deadband", {"collision_force": 2.0}, r"controller.collision_force = 2.0: must be > force_deadband"),
    ("collision-moment-deadband", {"collision_moment": 0.4},
     r"controller.collision_moment = 0.4: must be > moment_deadband"),
    ("rate-not-dividing", {"rate_hz": 300.0},
     r"controller.rate_hz = 300.0: must divide plant.rate_hz \(1000 Hz\) into a whole number of steps"),
    ("friction", {"friction": "ident"}, r"controller.friction = 'ident': must be one of 'identified', 'nominal' or 'none'"),
    ("qp-backend", {"qp_backend": "qpoases"}, r"controller.qp_backend = 'qpoases': must be one of 'daqp'"),
    ("obstacle-rows", {"obstacle_rows": "gjk"}, r"controller.obstacle_rows = 'gjk': must be one of 'damper' or 'vertex'"),
    ("accurate", {"accurate": "yes"}, r"controller.accurate = 'yes': must be true or false, not a string"),
    ("unknown", {"maj_sett": 20}, r"controller.maj_sett = 20: unknown key"),
]:
    run_case(f"controller-{id}", pattern, controller=keys)

# [[obstacles]]
run_case("obstacles-start-within-clearance",
         r"obstacles\[0\] = .*is 50.\d mm from link panda_hand at the start pose \(robot.q0\), closer than "
         r"controller.clearance = 0.06 m", obstacles=[{"box": {"center": [0.5535, 0.0, 0.4028], "size": [0.05, 0.05, 0.05]}}],
         controller={"clearance": 0.06})
for id, obstacles, pattern in [
    ("not-array", {"box": {}}, r"obstacles = .*must be an array of tables"),
    ("no-kind", [{}], r"obstacles\[0\] = \{\}: must have exactly one of the keys box, vertices or point"),
    ("two-kinds", [{"point": [1, 1, 1], "box": {"center": [1, 1, 1], "size": [1, 1, 1]}}],
     r"obstacles\[0\] = .*must have exactly one of the keys"),
    ("unknown-kind", [{"sphere": 1}], r"obstacles\[0\].sphere = 1: unknown key"),
    ("box-no-size", [{"box": {"center": [1, 1, 1]}}], r"obstacles\[0\].box.size = None: is required"),
    ("box-size-negative", [{"box": {"center": [1, 1, 1], "size": [0.1, -0.1, 0.6]}}],
     r"obstacles\[0\].box.size = \[0.1, -0.1, 0.6\]: every entry must be > 0"),
    ("box-size-huge", [{"box": {"center": [1, 1, 1], "size": [100.0, 1, 1]}}],
     r"obstacles\[0\].box.size = \[100.0, 1, 1\]: every entry must be in \(0, 10\] m"),
    ("box-far", [{"box": {"center": [100.0, 0, 0], "size": [1, 1, 1]}}],
     r"obstacles\[0\].box.center = \[100.0, 0, 0\]: every coordinate must be in \[-5, 5\] m"),
    ("box-rotation", [{"box": {"center": [1, 1, 1], "size": [1, 1, 1], "rotation": [[1, 0, 0], [0, 1, 0], [0, 0, 2]]}}],
     r"obstacles\[0\].box.rotation = .*must be a rotation matrix"),
    ("vertices-three", [{"vertices": [[0.3, -0.3, 0.0], [0.4, -0.3, 0.0], [0.35, -0.2, 0.0]]}],
     r"obstacles\[0\].vertices = .*must have at least 4 points"),
    ("vertices-far", [{"vertices": [[30, 0, 0], [31, 0, 0], [30, 1, 0], [30, 0, 1]]}],
     r"obstacles\[0\].vertices = .*every coordinate must be in \[-5, 5\] m"),
    ("point-scalar", [{"point": 0.6}], r"obstacles\[0\].point = 0.6: must be a list of numbers \(3 entries\)"),
    ("point-far", [{"point": [0.0, 0.0, 1e9]}], r"obstacles\[0\].point = .*every coordinate must be in \[-5, 5\] m"),
    ("point-string", [{"point": ["0.6", 0, 0]}], r"obstacles\[0\].point = .*must be a list of numbers"),
    ("start-overlap", [{"box": {"center": [0.3, 0.0, 0.5], "size": [0.2, 0.2, 0.2]}}],
     r"obstacles\[0\] = .*overlaps link panda_link\d's convex geometry by \d+.\d mm at the start pose"),
    ("start-overlaps-convex", [{"box": {"center": [0.48, 0.0, 0.4028], "size": [0.05, 0.05, 0.05]}}],
     r"obstacles\[0\] = .*overlaps link panda_hand's convex geometry by 17.\d mm at the start pose"),
    ("around-the-base", [{"box": {"center": [-0.12, 0.0, 0.03], "size": [0.06, 0.06, 0.06]}}],
     r"obstacles\[0\] = .*overlaps the robot's fixed base \(panda_link0\) by \d+.\d mm"),
]:
    run_case(f"obstacles-{id}", pattern, obstacles=obstacles)
run_case("obstacles-start-overlaps-capsule",  # the capsules enclose the convex geometry: they overlap first
         r"obstacles\[0\] = .*overlaps link panda_hand's capsule by 29.\d mm at the start pose",
         obstacles=[{"box": {"center": [0.5135, 0.0, 0.4028], "size": [0.05, 0.05, 0.05]}}],
         controller={"link_geometry": "capsules"})

# [[operator]]
for id, segments, pattern in [
    ("to-before-from", [{"from": 0.1, "to": 0.05}], r"operator\[0\].to = 0.05: must be > from \(0.1 s\)"),
    ("from-after-duration", [{"from": 0.5, "to": 0.6}], r"operator\[0\].from = 0.5: must be < duration \(0.2 s\)"),
    ("overlapping", [{"from": 0.0, "to": 0.1}, {"from": 0.05, "to": 0.2}],
     r"operator\[1\].from = 0.05: must be >= the previous segment's to \(0.1 s\)"),
    ("from-negative", [{"from": -1.0, "to": 0.1}], r"operator\[0\].from = -1.0: must be in \[0, 3600\] s"),
    ("force-1e9", [{"from": 0.0, "to": 0.1, "force": [1e9, 0, 0]}],
     r"operator\[0\].force = \[1000000000.0, 0, 0\]: its norm 1e\+09 must be <= 150 N"),
    ("force-1000", [{"from": 0.0, "to": 0.1, "force": [1000.0, 0, 0]}], r"operator\[0\].force = .*must be <= 150 N"),
    ("force-two", [{"from": 0.0, "to": 0.1, "force": [1, 2]}], r"operator\[0\].force = \[1, 2\]: must have 3 entries"),
    ("force-nan", [{"from": 0.0, "to": 0.1, "force": [float("nan"), 0, 0]}], r"operator\[0\].force = .*must be finite"),
    ("torque-huge", [{"from": 0.0, "to": 0.1, "torque": [0, 0, 500.0]}],
     r"operator\[0\].torque = .*must be <= 30 N m"),
    ("goal-and-force", [{"from": 0.0, "to": 0.1, "goal": [0.5, 0, 0.3], "force": [1, 0, 0]}],
     r"operator\[0\].goal = .*a segment is a push \(force/torque\) or a goal, not both"),
    ("goal-far", [{"from": 0.0, "to": 0.1, "goal": [50.0, 0, 0]}], r"operator\[0\].goal = .*in \[-5, 5\] m"),
    ("stiffness-no-goal", [{"from": 0.0, "to": 0.1, "stiffness": 100.0}],
     r"operator\[0\].stiffness = 100.0: is only allowed with goal"),
    ("stiffness-huge", [{"from": 0.0, "to": 0.1, "goal": [0.5, 0, 0.3], "stiffness": 1e7}],
     r"operator\[0\].stiffness = 10000000.0: must be in \(0, 5000\] N/m"),
    ("max-force-huge", [{"from": 0.0, "to": 0.1, "goal": [0.5, 0, 0.3], "max_force": 1e4}],
     r"operator\[0\].max_force = 10000.0: must be in \(0, 150\] N"),
    ("release-pushes", [{"from": 0.0, "to": 0.1, "enable": False, "force": [1, 0, 0]}],
     r"operator\[0\].enable = False: a released enabling device cannot push"),
    ("goal-orientation", [{"from": 0.0, "to": 0.1, "goal": [0.5, 0, 0.3], "orientation": True}],
     r"operator\[0\].orientation = True: a goal segment pulls the TCP"),
    ("ramp-negative", [{"from": 0.0, "to": 0.1, "ramp": -1.0}], r"operator\[0\].ramp = -1.0: must be in \[0, 60\] s"),
    ("enable-number", [{"from": 0.0, "to": 0.1, "enable": 0}], r"operator\[0\].enable = 0: must be true or false"),
]:
    run_case(f"operator-{id}", pattern, operator=segments)

# [[faults]]
for id, faults, pattern in [
    ("kind", [{"at": 0.1, "kind": "crash"}], r"faults\[0\].kind = 'crash': must be one of 'nan'"),
    ("at-after-duration", [{"at": 0.5, "kind": "nan"}], r"faults\[0\].at = 0.5: must be < duration \(0.2 s\)"),
    ("signal-drop", [{"at": 0.1, "kind": "drop", "signal": "q"}], r"faults\[0\].signal = 'q': is not used by kind 'drop'"),
    ("jump-qd", [{"at": 0.1, "kind": "jump", "signal": "qd"}], r"faults\[0\].signal = 'qd': a jump is a step in 'q'"),
    ("spike-huge", [{"at": 0.1, "kind": "spike", "magnitude": 1e9}],
     r"faults\[0\].magnitude = 1000000000.0: must be in \[-500, 500\] N m"),
    ("overrun-zero", [{"at": 0.1, "kind": "overrun", "magnitude": 0.0}],
     r"faults\[0\].magnitude = 0.0: must be in \(0, 1\] s"),
    ("cycles-zero", [{"at": 0.1, "kind": "nan", "cycles": 0}], r"faults\[0\].cycles = 0: must be an integer in \[1, 100000\]"),
    ("joint-beyond", [{"at": 0.1, "kind": "nan", "joint": 9}], r"faults\[0\].joint = 9: must be in \[1, 7\]"),
    ("joint-zero", [{"at": 0.1, "kind": "nan", "joint": 0}], r"faults\[0\].joint = 0: must be an integer in \[1, 64\]"),
    ("magnitude-nan-kind", [{"at": 0.1, "kind": "nan", "magnitude": 1.0}],
     r"faults\[0\].magnitude = 1.0: is not used by kind 'nan'"),
]:
    run_case(f"faults-{id}", pattern, faults=faults)

# [[store]]
for id, entries, pattern in [
    ("at-after-duration", [{"at": 0.5}], r"store\[0\].at = 0.5: must be < duration \(0.2 s\)"),
    ("at-decreasing", [{"at": 0.1}, {"at": 0.05}], r"store\[1\].at = 0.05: must be >= the previous entry's at"),
    ("name", [{"at": 0.1, "name": "9lives"}], r"store\[0\].name = '9lives': must be an identifier"),
    ("name-duplicate", [{"at": 0.1, "name": "a"}, {"at": 0.1, "name": "A"}], r"store\[1\].name = 'A': must be unique"),
    ("motion", [{"at": 0.1, "motion": "circle"}], r"store\[0\].motion = 'circle': must be one of 'joint' or 'linear'"),
    ("speed-joint", [{"at": 0.1, "speed": 2.0}], r"store\[0\].speed = 2.0: must be in \(0, 1\] for a joint move"),
    ("zone", [{"at": 0.1, "zone": -1.0}], r"store\[0\].zone = -1.0: must be in \[0, 1\] m"),
    ("zone-word", [{"at": 0.1, "zone": "coarse"}], r"store\[0\].zone = 'coarse': must be \"fine\" or a blend radius"),
]:
    run_case(f"store-{id}", pattern, store=entries)

# run's flags
case("run-out-is-file", ["run", "{tmp}/s.toml", "--out", "{tmp}/f"], r"--out = '.*f': is a file, not a directory",
     {"s.toml": scenario(), "f": "x"})
case("run-out-under-file", ["run", "{tmp}/s.toml", "--out", "{tmp}/f/sub"], r"--out = '.*f/sub': cannot be created",
     {"s.toml": scenario(), "f": "x"})
case("run-out-unwritable", ["run", "{tmp}/s.toml", "--out", "/proc/leadthrough-out"],
     r"--out = '/proc/leadthrough-out': is not writable", {"s.toml": scenario()})
case("run-out-foreign-files", ["run", "{tmp}/s.toml", "--out", "{tmp}/o"],
     r"--out = '.*o': holds metrics.json, program.toml, which leadthrough did not write there",
     {"s.toml": scenario(), "o/metrics.json": "{}", "o/program.toml": "mine", "o/notes.txt": "mine"})
case("run-out-empty", ["run", "{tmp}/s.toml", "--out", ""], r"--out = '': must name a directory", {"s.toml": scenario()})
case("run-no-out", ["run", "{tmp}/s.toml"], r"the following arguments are required: --out", {"s.toml": scenario()})
case("run-no-scenario", ["run", "--out", "{tmp}/o"], r"the following arguments are required: scenario")
case("run-unknown-flag", ["run", "{tmp}/s.toml", "--out", "{tmp}/o", "--fast"], r"unrecognized arguments: --fast",
     {"s.toml": scenario()})

# -- identify: flags and logs -----------------------------------------------------------------
ID = ["identify", "--out", "{tmp}/o", "--quiet"]
for id, flags, pattern in [
    ("holdout-zero", ["--log", "{tmp}/x.csv", "--holdout", "0"], r"--holdout = 0.0: must be in \[0.05, 0.95\]"),
    ("holdout-two", ["--holdout", "2"], r"--holdout = 2.0: must be in \[0.05, 0.95\]"),
    ("torque-delay", ["--torque-delay", "-1"], r"--torque-delay = -1.0: must be in \[0, 0.1\]"),
    ("seed", ["--seed", "-1"], r"--seed = -1: must be an integer >= 0"),
    ("seed-text", ["--seed", "one"], r"argument --seed: invalid int value: 'one'"),
    ("inertia-error", ["--inertia-error", "2"], r"--inertia-error = 2.0: must be in \[0, 0.5\]"),
    ("torque-noise", ["--torque-noise", "100"], r"--torque-noise = 100.0: must be in \[0, 10\]"),
    ("rate-low", ["--rate", "10"], r"--rate = 10.0: must be in \[100, 20000\]"),
    ("rate-high", ["--rate", "1e6"], r"--rate = 1000000.0: must be in \[100, 20000\]"),
    ("gain-zero", ["--gain", "0"], r"--gain = 0.0: must be in \[1, 1000\]"),
    ("gain-rate", ["--gain", "900", "--rate", "1000"], r"--gain = 900.0: must be <= --rate / 2 = 500"),
    ("viscous-negative", ["--viscous=-1"], r"--viscous = \[-1.0\]: every entry must be >= 0"),
    ("viscous-count", ["--viscous", "1,2"], r"--viscous = \[1.0, 2.0\]: must have 1 or 7 values"),
    ("viscous-text", ["--viscous", "a,b"], r"argument --viscous: 'a,b' is not a number"),
    ("static-huge", ["--static", "1e6"], r"--static = \[1000000.0\]: must be one or n values in \[0, 100\]"),
    ("method", ["--method", "magic"], r"argument --method: invalid choice: 'magic'"),
    ("robot-unknown", ["--robot", "kuka"], r"unknown robot 'kuka'"),
    ("robot-file-missing", ["--robot", "{tmp}/r.toml"], r"robot file '.*r.toml' does not exist"),
    ("urdf-no-tcp", ["--urdf", str(MY_ARM)], r"--tcp = None: is required with --urdf"),
    ("tcp-no-urdf", ["--tcp", "tool"], r"--tcp = 'tool': is only allowed with --urdf"),
    ("lock-no-urdf", ["--lock", "j1"], r"--lock = \['j1'\]: is only allowed with --urdf"),
    ("urdf-and-robot", ["--urdf", str(MY_ARM), "--tcp", "tool", "--robot", "ur5"],
     r"--urdf = '.*': give either --robot or --urdf, not both"),
    ("lock-unknown", ["--urdf", str(MY_ARM), "--tcp", "tool", "--lock", "j9"], r"locked joint 'j9' is not a movable joint"),
    ("urdf-missing", ["--urdf", "{tmp}/none.urdf", "--tcp", "tool"], r"URDF file '.*none.urdf' does not exist"),
    ("validation-without-log", ["--validation-log", "{tmp}/v.csv"], r"--validation-log = '.*v.csv': is only allowed with --log"),
    ("out-is-file", ["--log", "{tmp}/x.csv", "--out", "{tmp}/x.csv"], r"--out = '.*x.csv': is a file, not a directory"),
    ("out-unwritable", ["--out", "/proc/leadthrough-id"], r"--out = '/proc/leadthrough-id': is not writable"),
]:
    files = {"x.csv": "t,q1\n0,0\n"} if any("x.csv" in f for f in flags) else {}
    case(f"identify-{id}", ID + flags, pattern, files)
case("identify-scenario-excitation", ID + ["--scenario", "{tmp}/s.toml", "--excitation", "1e6"],
     r"--excitation = 1000000.0: must be in \(0, 600\]", {"s.toml": scenario()})
case("identify-scenario-speed", ID + ["--scenario", "{tmp}/s.toml", "--speed-fraction", "2"],
     r"--speed-fraction = 2.0: must be in \(0, 1\]", {"s.toml": scenario()})
case("identify-scenario-missing", ID + ["--scenario", "{tmp}/none.toml"], r"scenario file '.*none.toml' does not exist")
case("identify-scenario-foreign-outputs", ["identify", "--scenario", "{tmp}/s.toml", "--out", "{tmp}/o", "--yes"],
     r"--out = '.*o': holds inertia.toml, which leadthrough did not write there",
     {"s.toml": scenario(), "o/inertia.toml": "mine"})
case("identify-foreign-outputs", ID, r"--out = '.*o': holds friction.toml, which leadthrough did not write there",
     {"o/friction.toml": "mine"})

N = 7
HEADER = "t," + ",".join(f"{s}{i}" for s in ("q", "qd", "tau") for i in range(1, N + 1))


def log_text(rows: int = 50, rate: float = 1000.0, value: float | None = None, cell: tuple | None = None,
             header: str = HEADER) -> str:
    t = np.arange(rows) / rate
    data = np.column_stack([t] + [np.sin(t * (i + 1)) * 0.1 for i in range(3 * N)])
    if value is not None:
        data[5, 1 + 2 * N] = value  # tau1 of the 6th row
    lines = [header] + [",".join(f"{v:.9g}" for v in row) for row in data]
    if cell is not None:
        row, col, text = cell
        parts = lines[row].split(",")
        parts[col] = text
        lines[row] = ",".join(parts)
    return "\n".join(lines) + "\n"


LOG = ["identify", "--log", "{tmp}/log.csv", "--out", "{tmp}/o", "--quiet"]
for id, text, pattern in [
    ("missing", None, r"log.csv: no such file"),
    ("empty", "", r"log.csv: empty file"),
    ("header-only", HEADER + "\n", r"log.csv: has 0 data rows, at least 2 are needed"),
    ("binary", b"\x89PNG\r\n\x1a\n\x00\x00\xff\xfe", r"log.csv: not a text \(CSV\) file"),
    ("no-time", log_text(header=HEADER.replace("t,", "time_s,", 1)), r"log.csv: missing column 't'"),
    ("missing-column", log_text(header=HEADER.replace("qd2", "qdx")), r"log.csv: missing column 'qd2'"),
    ("six-joints", "t," + ",".join(f"{s}{i}" for s in ("q", "qd", "tau") for i in range(1, 7)) + "\n0" + ",0" * 18 + "\n",
     r"log.csv: has columns for 6 joints \(up to q6\), the robot has 7 joints"),
    ("duplicate-column", log_text(header=HEADER.replace("qd2", "qd1")), r"log.csv: line 1: column 'qd1' appears twice"),
    ("nan", log_text(value=float("nan")), r"log.csv: line 7, column 'tau1': value nan is not finite"),
    ("text-cell", log_text(cell=(3, 2, "abc")), r"log.csv: line 4, column 'q2': 'abc' is not a number"),
    ("short-row", log_text() + "0.5,1\n", r"log.csv: line 52: has 2 values, the header has 22 columns"),
    ("time-back", log_text(cell=(4, 0, "0")), r"log.csv: line 5, column 't': time 0 s is not after"),
    ("huge-1e200", log_text(value=1e200), r"log.csv: line 7, column 'tau1': value 1e\+200 is outside \[-100000, 100000\] N m"),
    ("huge-1e300", log_text(value=1e300), r"log.csv: line 7, column 'tau1': value 1e\+300 is outside"),
    ("q-huge", log_text(cell=(3, 1, "1e9")), r"log.csv: line 4, column 'q1': value 1e\+09 is outside \[-100, 100\] rad"),
    ("too-slow", log_text(rows=400, rate=30.0), r"log.csv: sampled at 30 Hz, too slowly for identification"),
    ("too-short", log_text(rows=30), r"log.csv.*too few to filter"),
]:
    files = {} if text is None else {"log.csv": text}
    case(f"identify-log-{id}", LOG, pattern, files)
case("identify-log-directory", ["identify", "--log", "{tmp}", "--out", "{tmp}/o"], r"is a directory, not a CSV file")
case("identify-validation-missing", LOG + ["--validation-log", "{tmp}/v.csv"], r"v.csv: no such file",
     {"log.csv": log_text(rows=3000)})

# -- programs (export and replay) --------------------------------------------------------------
_PANDA = load_robot("panda")


def _program_dict() -> dict:
    waypoints = []
    for i, dq in enumerate((0.0, 0.2, -0.2)):
        q = np.array(_PANDA.home) + dq
        pose = _PANDA.tcp_pose(q)
        waypoints.append(Waypoint.from_pose(f"p{i}", "joint" if i != 1 else "linear", q, pose.position,
                                            pose.rotation, speed=0.3 if i != 1 else 0.1))
    return program_from_waypoints("cell", _PANDA, waypoints).to_dict()


PROGRAM = _program_dict()


def program(mutate=None, fmt: str = "toml") -> str:
    data = copy.deepcopy(PROGRAM)
    if mutate is not None:
        mutate(data)
    return json.dumps(data) if fmt == "json" else tomli_w.dumps(data)


def _set(path, value):
    def mutate(data):
        target = data
        for key in path[:-1]:
            target = target[key]
        if value is None:
            del target[path[-1]]
        else:
            target[path[-1]] = value
    return mutate


def _negate_quaternion(data):
    data["waypoints"][1]["quaternion"] = [-v for v in data["waypoints"][1]["quaternion"]]


def _shift_position(data):
    data["waypoints"][2]["position"][0] += 0.01


def _outside_limits(data):
    data["waypoints"][0]["q"][3] = 0.1


PROGRAM_CASES = {
    "unknown-key": (_set(["colour"], "red"), r"colour = 'red': unknown key"),
    "format": (_set(["format"], "ur-program"), r"format = 'ur-program': must be 'leadthrough-program'"),
    "version": (_set(["version"], 2), r"version = 2: this leadthrough reads program version 1"),
    "no-waypoints": (_set(["waypoints"], None), r"waypoints = None: is required"),
    "empty-waypoints": (_set(["waypoints"], []), r"waypoints = \[\]: a program needs at least one waypoint"),
    "speed": (_set(["waypoints", 0, "speed"], 1.5), r"waypoints\[0\].speed = 1.5: must be in \(0, 1\] for a joint move"),
    "linear-speed": (_set(["waypoints", 1, "speed"], 50.0), r"waypoints\[1\].speed = 50.0: must be in \(0, 5\] m/s"),
    "zone": (_set(["waypoints", 0, "zone"], -0.1), r"waypoints\[0\].zone = -0.1: must be in \[0, 1\] m"),
    "name": (_set(["waypoints", 0, "name"], "1st"), r"waypoints\[0\].name = '1st': must be an identifier"),
    "duplicate": (_set(["waypoints", 1, "name"], "P0"), r"waypoints\[1\].name = 'P0': must be unique"),
    "q-count": (_set(["waypoints", 0, "q"], [0.0, 0.0]), r"waypoints\[0\].q = \[0.0, 0.0\]: must have 7 entries"),
    "quaternion-norm": (_set(["waypoints", 0, "quaternion"], [1.0, 1.0, 0.0, 0.0]),
                        r"waypoints\[0\].quaternion = \[1.0, 1.0, 0.0, 0.0\]: must be a unit quaternion"),
    "quaternion-sign": (_negate_quaternion, r"waypoints\[1\].quaternion = \[-0.1064.*: must have w >= 0 \(the same "
                                            r"rotation is \[0.1064"),
    "motion": (_set(["waypoints", 0, "motion"], "circular"), r"waypoints\[0\].motion = 'circular': must be one of"),
    "robot-joints": (_set(["robot", "joints"], ["a"] * 7), r"robot.joints = \['a', .*the program was taught on 'panda'"),
    "limits-negative": (_set(["robot", "velocity_limits"], [-1.0] * 7), r"robot.velocity_limits = .*must be"),
    "limits-huge": (_set(["robot", "acceleration_limits"], [1e9] * 7),
                    r"robot.acceleration_limits = .*every entry must be in \[0, 1000\] rad/s\^2"),
    "q-huge": (_set(["waypoints", 0, "q"], [1e9] * 7), r"waypoints\[0\].q = .*every entry must be in \[-100, 100\] rad"),
    "position-far": (_set(["waypoints", 0, "position"], [0.0, 0.0, 1e3]),
                     r"waypoints\[0\].position = .*every entry must be in \[-5, 5\] m"),
    "t-negative": (_set(["waypoints", 0, "t"], -1.0), r"waypoints\[0\].t = -1.0: must be in \[0, 1e\+07\] s"),
}
for id, (mutate, pattern) in PROGRAM_CASES.items():
    case(f"export-program-{id}", ["export", "{tmp}/p.toml", "--format", "rapid"], pattern, {"p.toml": program(mutate)})
for id in ("quaternion-sign", "speed", "robot-joints"):
    mutate, pattern = PROGRAM_CASES[id]
    case(f"replay-program-{id}", ["replay", "{tmp}/p.toml", "--quiet"], pattern, {"p.toml": program(mutate)})
    case(f"export-json-{id}", ["export", "{tmp}/p.json", "--format", "rapid"], pattern,
         {"p.json": program(mutate, "json")})
# what export checks against the robot, as replay does: refusals name the waypoint
for id, mutate, pattern in [
    ("outside-limits", _outside_limits,
     r"refused at waypoint 'p0' \(waypoints\[0\]\): joint panda_joint4 = 0.1 rad is outside its limits"),
    ("pose-not-fk", _shift_position,
     r"refused at waypoint 'p2' \(waypoints\[2\]\): its stored pose is 10.000 mm / 0.0000 deg away"),
]:
    case(f"export-{id}", ["export", "{tmp}/p.toml", "--format", "rapid"], "export " + pattern, {"p.toml": program(mutate)})
    case(f"replay-{id}", ["replay", "{tmp}/p.toml", "--quiet"], "replay " + pattern.replace(r"\]\)", r"\], joint move\)"),
         {"p.toml": program(mutate)})
case("export-unbundled-robot", ["export", "{tmp}/p.toml", "--format", "json"],
     r"the program's robot 'my_arm' is not a bundled robot: give --scenario", {"p.toml": program(_set(["robot", "name"], "my_arm"))})
case("export-urscript-7-joints", ["export", "{tmp}/p.toml", "--format", "urscript"],
     r"URScript export: robot 'panda' has 7 joints", {"p.toml": program()})
case("export-missing", ["export", "{tmp}/none.toml", "--format", "rapid"], r"program file '.*none.toml' does not exist")
case("export-directory", ["export", "{tmp}", "--format", "rapid"], r"program file '.*' is a directory")
case("export-not-toml", ["export", "{tmp}/p.toml", "--format", "rapid"], r"program file '.*p.toml' is not valid TOML",
     {"p.toml": "format = \n"})
case("export-not-json", ["export", "{tmp}/p.json", "--format", "rapid"], r"program file '.*p.json' is not valid JSON",
     {"p.json": "{format"})
case("export-json-list", ["export", "{tmp}/p.json", "--format", "rapid"], r"must be a table, not a list",
     {"p.json": "[1, 2]"})
case("export-format", ["export", "{tmp}/p.toml", "--format", "krl"], r"argument --format: invalid choice: 'krl'",
     {"p.toml": program()})
case("export-no-format", ["export", "{tmp}/p.toml"], r"the following arguments are required: --format", {"p.toml": program()})
case("export-out-directory", ["export", "{tmp}/p.toml", "--format", "rapid", "--out", "{tmp}"],
     r"--out '.*' is a directory; give a file name", {"p.toml": program()})
case("export-out-is-program", ["export", "{tmp}/p.toml", "--format", "json", "--out", "{tmp}/p.toml"],
     r"--out '.*p.toml' would overwrite the program file", {"p.toml": program()})
case("export-out-unwritable", ["export", "{tmp}/p.toml", "--format", "rapid", "--out", "/proc/x/p.mod"],
     r"--out = '/proc/x': is not writable", {"p.toml": program()})
case("export-out-foreign", ["export", "{tmp}/p.toml", "--format", "rapid"],
     r"--out = '.*': holds p.mod, which leadthrough did not write there", {"p.toml": program(), "p.mod": "MODULE mine"})
case("export-scenario-missing", ["export", "{tmp}/p.toml", "--format", "rapid", "--scenario", "{tmp}/s.toml"],
     r"scenario file '.*s.toml' does not exist", {"p.toml": program()})
case("replay-missing", ["replay", "{tmp}/none.toml"], r"program file '.*none.toml' does not exist")
case("replay-scenario-bad", ["replay", "{tmp}/p.toml", "--scenario", "{tmp}/s.toml"], r"controller.v_max = 9.0: must be",
     {"p.toml": program(), "s.toml": scenario(controller={"v_max": 9.0})})
case("replay-scenario-other-robot", ["replay", "{tmp}/p.toml", "--scenario", "{tmp}/s.toml"],
     r"robot.joints = .*the robot 'ur5' has joints", {"p.toml": program(), "s.toml": scenario(robot={"model": "ur5"})})
case("replay-out-is-file", ["replay", "{tmp}/p.toml", "--out", "{tmp}/p.toml"], r"--out = '.*p.toml': is a file",
     {"p.toml": program()})
case("replay-out-foreign", ["replay", "{tmp}/p.toml"], r"--out = '.*': holds replay.json, which leadthrough did not",
     {"p.toml": program(), "replay.json": "{}"})
case("replay-unbundled-robot", ["replay", "{tmp}/p.toml"], r"the program's robot 'my_arm' is not a bundled robot",
     {"p.toml": program(_set(["robot", "name"], "my_arm"))})

# -- drive (issue 16): the real-robot keys of the scenario, and its flags ---------------------------
REAL = {"urdf": str(MY_ARM), "tcp": "tool", "locked_joints": ["gripper_joint"]}
DRIVE = ["drive", "{tmp}/s.toml", "--out", "{tmp}/o", "--quiet"]
for id, changes, pattern in [
    ("driver-unknown", {"robot": {"driver": "kuka"}}, r"robot.driver = 'kuka': must be one of"),
    ("franka-no-host", {"robot": {**REAL, "driver": "franka"}}, r"robot.host = None: is required with robot.driver"),
    ("egm-no-signals", {"robot": {**REAL, "driver": "egm"}}, r"robot.torque_signals = None: is required"),
    ("egm-port", {"robot": {**REAL, "driver": "egm", "port": 70000, "torque_signals": [0, 1, 2]}},
     r"robot.port = 70000: must be an integer in \[0, 65535\]"),
    ("egm-scale-zero", {"robot": {**REAL, "driver": "egm", "torque_signals": [0, 1, 2], "torque_scale": 0.0}},
     r"robot.torque_scale = 0.0: must be non-zero"),
    ("egm-scale-huge", {"robot": {**REAL, "driver": "egm", "torque_signals": [0, 1, 2], "torque_scale": 1e9}},
     r"robot.torque_scale = 1000000000.0: every entry must be in \[-10000, 10000\]"),
    ("real-q0", {"robot": {**REAL, "driver": "franka", "host": "10.0.0.2", "q0": [0.0, 0.0, 0.0]}},
     r"robot.q0 = .*is only for the simulated robot"),
    ("real-bundled", {"robot": {"model": "panda", "driver": "franka", "host": "10.0.0.2"}},
     r"robot.model = 'panda': a real robot .* needs its own model"),
    ("real-plant", {"robot": {**REAL, "driver": "franka", "host": "10.0.0.2"}, "plant": {"seed": 2}},
     r"plant = .*is only for the simulated robot"),
    ("buffer-huge", {"controller": {"buffer": 10**10}}, r"controller.buffer = 10000000000: must be an integer in"),
    ("force-huge", {"operator": [{"from": 0.0, "to": 0.1, "force": [1e9, 0, 0]}]}, r"must be <= 150 N"),
]:
    case(f"drive-{id}", DRIVE, pattern, {"s.toml": scenario(**changes)})
case("drive-out-is-file", ["drive", "{tmp}/s.toml", "--out", "{tmp}/s.toml"], r"--out = '.*s.toml': is a file",
     {"s.toml": scenario()})
case("drive-out-unwritable", ["drive", "{tmp}/s.toml", "--out", "/proc/leadthrough-drive"], r"is not writable",
     {"s.toml": scenario()})
case("drive-out-foreign", DRIVE, r"--out = '.*o': holds program.toml, which leadthrough did not write there",
     {"s.toml": scenario(), "o/program.toml": "mine"})
case("drive-out-foreign-export", DRIVE, r"--out = '.*o': holds program.mod, which leadthrough did not write there",
     {"s.toml": scenario(), "o/program.mod": "MODULE mine\nENDMODULE\n"})
case("drive-missing", ["drive", "{tmp}/none.toml", "--out", "{tmp}/o"], r"scenario file '.*none.toml' does not exist")
case("drive-no-out", ["drive", "{tmp}/s.toml"], r"the following arguments are required: --out", {"s.toml": scenario()})
case("drive-unknown-flag", ["drive", "{tmp}/s.toml", "--out", "{tmp}/o", "--fast"], r"unrecognized arguments: --fast",
     {"s.toml": scenario()})

# -- the other commands' flags, and the top level --------------------------------------------------
CAMPAIGN_HEADER = ('{"format": "leadthrough-campaign-runs", "version": 1, "runs": 4, "seed": 0, "robots": ["panda"], '
                   '"robot_files_sha256": {}}\n')
_FLAT_ARM = ('<robot name="f"><link name="b"/><link name="c"><inertial><mass value="1"/><inertia ixx="0.01" '
             'iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial><collision><geometry><mesh filename="flat.obj"/>'
             '</geometry></collision></link><joint name="j" type="revolute"><parent link="b"/><child link="c"/>'
             '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint></robot>')
case("campaign-robot-the-simulator-refuses", ["campaign", "--robot", "{tmp}/f.toml", "--runs", "1", "--out", "{tmp}/c"],
     r"MuJoCo cannot build the simulated f from f.urdf: at least 4 vertices required; Element name 'flat'",
     {"f.toml": 'name = "f"\nurdf = "f.urdf"\ntcp = "c"\n', "f.urdf": _FLAT_ARM,
      "flat.obj": "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nf 1 2 3\n"})
case("campaign-runs-zero", ["campaign", "--runs", "0", "--out", "{tmp}/c"], r"--runs = 0: must be an integer >= 1")
case("campaign-runs-text", ["campaign", "--runs", "many"], r"argument --runs: invalid int value: 'many'")
case("campaign-processes-text", ["campaign", "--processes", "all"], r"argument --processes: invalid int value")
case("campaign-seed-negative", ["campaign", "--seed", "-1", "--out", "{tmp}/c"], r"--seed = -1: must be an integer >= 0")
case("campaign-runs-huge", ["campaign", "--runs", "100000000", "--out", "{tmp}/c"],
     r"--runs = 100000000: must be an integer <= 10000000")
case("campaign-processes-zero", ["campaign", "--processes", "0", "--out", "{tmp}/c"],
     r"--processes = 0: must be an integer >= 1")
case("campaign-robot-missing", ["campaign", "--robot", "{tmp}/none.toml", "--out", "{tmp}/c"],
     r"robot file '.*none.toml' does not exist")
case("campaign-robot-twice", ["campaign", "--robot", "ur5", "--robot", "ur5", "--out", "{tmp}/c"],
     r"--robot = 'ur5': is given twice")
case("campaign-backend-unknown", ["campaign", "--backend", "spark"], r"argument --backend: invalid choice: 'spark'")
case("campaign-address-local", ["campaign", "--address", "10.0.0.1:6379", "--out", "{tmp}/c"],
     r"--address = '10.0.0.1:6379': is only allowed with --backend ray")
case("campaign-processes-address", ["campaign", "--backend", "ray", "--address", "10.0.0.1:6379", "--processes", "4",
                                     "--out", "{tmp}/c"], r"--processes = 4: is not allowed with --address")
case("campaign-resume-nothing", ["campaign", "--resume", "{tmp}"], r"--resume = '.*': holds no campaign \(runs.jsonl not found\)")
case("campaign-resume-and-out", ["campaign", "--resume", "{tmp}/a", "--out", "{tmp}/b"],
     r"--out = '.*b': is not allowed with --resume")
case("campaign-resume-bad-header", ["campaign", "--resume", "{tmp}/c"],
     r"runs.jsonl does not start with a leadthrough campaign header", {"c/runs.jsonl": "not json\n"})
case("campaign-resume-other-runs", ["campaign", "--resume", "{tmp}/c", "--runs", "5"],
     r"--runs = 5: differs from the resumed campaign's 4 \(leave it out\)", {"c/runs.jsonl": CAMPAIGN_HEADER})
case("campaign-out-holds-foreign-runs", ["campaign", "--runs", "1", "--out", "{tmp}/c"],
     r"holds runs.jsonl, which leadthrough did not write there", {"c/runs.jsonl": "someone's\n"})
case("demo-unknown-flag", ["demo", "--fast"], r"unrecognized arguments: --fast")
case("no-command", [], r"the following arguments are required: command")
case("unknown-command", ["fly"], r"argument command: invalid choice: 'fly'")


def _materialise(c: Case, tmp: Path) -> list[str]:
    for name, content in c.files.items():
        path = tmp / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)
    return [a.replace("{tmp}", str(tmp)) for a in c.argv]


def test_the_table_is_large_and_covers_every_command():
    assert len(CASES) >= 150
    assert len({c.id for c in CASES}) == len(CASES)
    assert {c.command for c in CASES} >= set(COMMANDS)


@pytest.mark.parametrize("c", CASES, ids=lambda c: c.id)
def test_bad_input_gives_one_line_and_exit_2(c, tmp_path, capfd):
    argv = _materialise(c, tmp_path)
    result = run_inprocess(argv, capfd)
    assert result.out == ""
    assert_one_line(result, c.command, c.code, c.pattern)


@pytest.mark.parametrize("c", [c for c in CASES if c.fresh], ids=lambda c: c.id)
def test_bad_input_in_a_fresh_interpreter(c, tmp_path):
    """Where C++ libraries print on the process's real stderr, the user still sees one line."""
    argv = _materialise(c, tmp_path)
    result = run_subprocess(argv, cwd=tmp_path)
    assert result.out == ""
    assert_one_line(result, c.command, c.code, c.pattern)
