"""The docs say what the program does: every error message they show is one the program
prints, verbatim, for the input of a case here; and every case's message is in the docs.

A documented line may shorten a long list with ``...`` (it then matches any text there).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from cli_harness import run_inprocess

DOCS = Path(__file__).parents[1] / "docs"
README = Path(__file__).parents[1] / "README.md"
ERROR_LINE = re.compile(r"^(leadthrough \w+: (error|failed|interrupted)|replay refused|export refused)")


@dataclass
class DocCase:
    id: str
    doc: str  # the file under docs/ that shows the message
    argv: list[str]
    files: dict = field(default_factory=dict)
    prepare: object = None  # callable(monkeypatch, tmp) for what a file cannot do


def _scenario(**changes) -> str:
    data = {"name": "doc", "duration": 2.0, "controller": {"friction": "nominal"}}
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(data.get(key), dict):
            data[key].update(value)
        else:
            data[key] = value
    return tomli_w.dumps(data)


RUN = ["run", "s.toml", "--out", "out", "--quiet", "--no-figures"]


def run(id, **changes):
    return DocCase(id, "scenarios.md", RUN, {"s.toml": _scenario(**changes)})


def _unstable(monkeypatch, tmp):
    from leadthrough.sim.hand import ScriptedOperator

    original = ScriptedOperator.at

    def at(self, t, tcp):
        wrench = original(self, t, tcp)
        if t >= 0.1:
            wrench[:] = [1e9, 0.0, 0.0, 0.0, 0.0, 0.0]
        return wrench

    monkeypatch.setattr(ScriptedOperator, "at", at)


INERTIAL = '<inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>'
ARM_URDF = f"""<robot name="arm">
  <link name="base">{INERTIAL}</link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="link1"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="20" velocity="2"/></joint>
  <link name="link1">{INERTIAL}</link>
  <joint name="j2" type="revolute"><parent link="link1"/><child link="link2"/><origin xyz="0 0 0.3"/>
    <axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="20" velocity="2"/></joint>
  <link name="link2"/>
  <joint name="tool_joint" type="fixed"><parent link="link2"/><child link="tool"/><origin xyz="0 0 0.3"/></joint>
  <link name="tool"/>
</robot>
"""

# example-robot-data's SO-101: 5 joints once its gripper is locked (docs/robots.md)
SO101 = ('name = "so101"\nurdf = "package://example-robot-data/robots/so_arm_description/urdf/so101.urdf"\n'
         'tcp = "gripper_frame_link"\nlocked_joints = ["gripper"]\n')

CASES = [
    run("unknown-controller-key", controller={"maj_sett": 20}),
    run("unknown-top-key", durration=3),
    DocCase("name-missing", "scenarios.md", RUN, {"s.toml": "duration = 2.0\n"}),
    run("duration-zero", duration=0),
    run("v-max", controller={"v_max": -0.1}),
    run("w-max", controller={"w_max_deg": 0}),
    run("buffer-float", controller={"buffer": 50.0}),
    run("buffer-huge", controller={"buffer": 10_000_000_000}),
    run("maj-set", controller={"buffer": 20}),
    run("maj-reset", controller={"maj_reset": 30}),
    run("rate", controller={"rate_hz": 3000}),
    run("rate-divide", controller={"rate_hz": 300.0}),
    run("friction", controller={"friction": "ident"}),
    run("accurate", controller={"accurate": "yes"}),
    run("admittance-mass", controller={"admittance_mass": 0.2}),
    run("clik-kp", controller={"clik_kp": 20000}),
    run("clik-kd", controller={"clik_kd": 300}),
    run("activation", controller={"activation_distance": 0.05}),
    run("qp-backend", controller={"qp_backend": "qpoases"}),
    run("collision-force", controller={"collision_force": 2.0}),
    run("plant-rate", plant={"rate_hz": 50}),
    run("servo-bandwidth", plant={"rate_hz": 100, "servo_bandwidth_hz": 60.0}),
    run("viscous-count", plant={"viscous": [0.5, 0.5]}),
    run("q0-outside", robot={"q0": [0.0] * 7}),
    run("urdf-and-model", robot={"model": "panda", "urdf": "x.urdf"}),
    run("urdf-no-tcp", robot={"urdf": "x.urdf"}),
    run("unknown-robot", robot={"model": "kuka"}),
    run("operator-consecutive", operator=[{"from": 0.0, "to": 0.5}, {"from": 0.4, "to": 0.8}]),
    run("operator-after-duration", operator=[{"from": 2.5, "to": 3.0}]),
    run("operator-goal-and-force", operator=[{"from": 0.1, "to": 0.5, "goal": [0.5, 0, 0.3], "force": [1, 0, 0]}]),
    run("operator-stiffness", operator=[{"from": 0.1, "to": 0.5, "stiffness": 100.0}]),
    run("operator-release-push", operator=[{"from": 0.1, "to": 0.5, "enable": False, "force": [1, 0, 0]}]),
    run("operator-goal-orientation", operator=[{"from": 0.1, "to": 0.5, "goal": [0.5, 0, 0.3], "orientation": True}]),
    run("operator-force", operator=[{"from": 0.1, "to": 0.5, "force": [1e9, 0, 0]}]),
    run("operator-table", operator={"from": 0.1}),
    run("fault-kind", faults=[{"at": 0.5, "kind": "crash"}]),
    run("fault-signal", faults=[{"at": 0.5, "kind": "drop", "signal": "q"}]),
    run("fault-joint", faults=[{"at": 0.5, "kind": "nan", "joint": 9}]),
    run("box-size", obstacles=[{"box": {"center": [0.5, 0.5, 0.3], "size": [0.1, -0.1, 0.6]}}]),
    run("box-rotation", obstacles=[{"box": {"center": [0.5, 0.5, 0.3], "size": [0.1, 0.1, 0.6],
                                            "rotation": [[1, 0, 0], [0, 1, 0], [0, 0, 2]]}}]),
    run("vertices", obstacles=[{"vertices": [[0.3, -0.3, 0.0], [0.4, -0.3, 0.0], [0.35, -0.2, 0.0]]}]),
    run("obstacle-far", obstacles=[{"point": [100.0, 0.0, 0.4]}]),
    run("obstacle-base", obstacles=[{"box": {"center": [-0.12, 0.0, 0.03], "size": [0.06, 0.06, 0.06]}}]),
    run("obstacle-convex", obstacles=[{"box": {"center": [0.48, 0.0, 0.4028], "size": [0.05, 0.05, 0.05]}}]),
    run("obstacle-capsule", obstacles=[{"box": {"center": [0.5135, 0.0, 0.4028], "size": [0.05, 0.05, 0.05]}}],
        controller={"link_geometry": "capsules"}),
    run("obstacle-clearance", obstacles=[{"box": {"center": [0.5535, 0.0, 0.4028], "size": [0.05, 0.05, 0.05]}}],
        controller={"clearance": 0.06}),
    DocCase("scenario-missing", "scenarios.md", ["run", "none.toml", "--out", "out"]),
    DocCase("scenario-not-toml", "scenarios.md", ["run", "bad.toml", "--out", "out"], {"bad.toml": 'name = "x\n'}),
    DocCase("out-foreign", "scenarios.md", RUN, {"s.toml": _scenario(), "out/program.toml": "mine"}),
    DocCase("unstable", "scenarios.md", RUN, {"s.toml": _scenario(duration=0.5)}, prepare=_unstable),
    DocCase("urdf-no-inertial", "robots.md", ["run", "arm.toml", "--out", "out"],
            {"arm.toml": _scenario(robot={"urdf": "arm.urdf", "tcp": "tool"}), "arm.urdf": ARM_URDF}),
    DocCase("arm-five-joints", "robots.md", ["run", "s.toml", "--out", "out"],
            {"s.toml": _scenario(robot={"model": "so101.toml"}), "so101.toml": SO101}),
]


def _log(rows=400, rate=1000.0, header=None, cell=None) -> str:
    n = 7
    header = header or "t," + ",".join(f"{s}{i}" for s in ("q", "qd", "tau") for i in range(1, n + 1))
    t = np.arange(rows) / rate
    data = np.column_stack([t] + [0.1 * np.sin((i + 1) * t) for i in range(3 * n)])
    lines = [header] + [",".join(f"{v:.9g}" for v in row) for row in data]
    if cell is not None:
        row, col, text = cell
        parts = lines[row].split(",")
        parts[col] = text
        lines[row] = ",".join(parts)
    return "\n".join(lines) + "\n"


IDENTIFY = ["identify", "--log", "log.csv", "--out", "out", "--quiet"]
SIX = "t," + ",".join(f"{s}{i}" for s in ("q", "qd", "tau") for i in range(1, 7))
CASES += [
    DocCase("log-missing-column", "identification.md", IDENTIFY, {"log.csv": _log(header=_log().split("\n")[0]
                                                                                 .replace("qd2", "qdx"))}),
    DocCase("log-nan", "identification.md", IDENTIFY, {"log.csv": _log(cell=(4, 8, "nan"))}),
    DocCase("log-time", "identification.md", IDENTIFY, {"log.csv": _log(cell=(3, 0, "0.001"))}),
    DocCase("log-six-joints", "identification.md", IDENTIFY, {"log.csv": SIX + "\n0" + ",0" * 18 + "\n1" + ",0" * 18 + "\n"}),
    DocCase("log-huge", "identification.md", IDENTIFY, {"log.csv": _log(cell=(6, 15, "1e300"))}),
    DocCase("log-slow", "identification.md", IDENTIFY, {"log.csv": _log(rate=30.0)}),
    DocCase("holdout", "identification.md", IDENTIFY + ["--holdout", "1"], {"log.csv": _log()}),
]



def _program_text(mutate) -> str:
    from leadthrough.io.robot_files import load_robot
    from leadthrough.teach.program import Waypoint, program_from_waypoints

    panda = load_robot("panda")
    waypoints = []
    for name, dq, motion, speed in (("left", 0.3, "joint", 0.2), ("front", -0.2, "linear", 0.1)):
        q = np.array(panda.home) + dq
        pose = panda.tcp_pose(q)
        waypoints.append(Waypoint.from_pose(name, motion, q, pose.position, pose.rotation, speed=speed))
    data = program_from_waypoints("teach", panda, waypoints).to_dict()
    mutate(data)
    return tomli_w.dumps(data)


def _speed(data):
    data["waypoints"][1]["motion"] = "joint"
    data["waypoints"][1]["speed"] = 1.5


def _sign(data):
    data["waypoints"][1]["quaternion"] = [-v for v in data["waypoints"][1]["quaternion"]]


def _limits(data):
    data["waypoints"][0]["q"][3] = 0.1


CASES += [
    DocCase("program-speed", "programs.md", ["export", "out/teach/program.toml", "--format", "rapid"],
            {"out/teach/program.toml": _program_text(_speed)}),
    DocCase("program-sign", "programs.md", ["export", "out/teach/program.toml", "--format", "rapid"],
            {"out/teach/program.toml": _program_text(_sign)}),
    DocCase("program-limits", "programs.md", ["export", "out/teach/program.toml", "--format", "rapid"],
            {"out/teach/program.toml": _program_text(_limits)}),
]


def _run(case: DocCase, tmp: Path, capfd, monkeypatch) -> str:
    for name, text in case.files.items():
        path = tmp / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    monkeypatch.chdir(tmp)
    if case.prepare is not None:
        case.prepare(monkeypatch, tmp)
    result = run_inprocess(case.argv, capfd)
    messages = result.messages
    assert len(messages) == 1, messages
    assert result.code in (1, 2)
    return messages[0]


def _documented(doc: str) -> list[str]:
    """The error lines of a document: lines of its code blocks, and inline code spans."""
    text = (DOCS / doc).read_text() if doc != "README.md" else README.read_text()
    lines = []
    for block in re.findall(r"```[a-z]*\n(.*?)```", text, flags=re.S):
        lines += [line for line in block.splitlines() if ERROR_LINE.match(line)]
    for span in re.findall(r"`([^`\n]+)`", re.sub(r"```.*?```", "", text, flags=re.S)):
        if "<" in span or span.endswith("..."):
            continue  # a format, not a message
        if re.match(r"^leadthrough \w+: error: ", span) or re.match(r"^[\w./-]+\.toml: \w", span):
            lines.append(span)
    return lines


def _matches(doc_line: str, line: str) -> bool:
    if "..." not in doc_line:
        return doc_line == line
    pattern = ".*".join(re.escape(part) for part in doc_line.split("..."))
    return re.fullmatch(pattern, line) is not None


def _produced_text(line: str) -> list[str]:
    """The line as docs may show it: whole, or without the ``leadthrough CMD: error: `` prefix
    (programs.md quotes the loader's message)."""
    return [line, re.sub(r"^leadthrough \w+: error: ", "", line)]


CAMPAIGN_HEADER = ('{"format": "leadthrough-campaign-runs", "version": 1, "runs": 4, "seed": 0, "robots": ["panda"], '
                   '"robot_files_sha256": {}}\n')
CAMPAIGN_MANIFEST = '{"format": "leadthrough-outputs", "version": 1, "files": {"runs.jsonl": {"command": "campaign"}}}'


def _no_ray(monkeypatch, tmp):
    import sys

    monkeypatch.setitem(sys.modules, "ray", None)  # import ray: ImportError


CASES += [
    DocCase("campaign-seed", "campaign.md", ["campaign", "--seed", "-1", "--out", "c"]),
    DocCase("campaign-exists", "campaign.md", ["campaign", "--runs", "2", "--out", "c"],
            {"c/runs.jsonl": CAMPAIGN_HEADER, "c/.leadthrough-outputs.json": CAMPAIGN_MANIFEST}),
    DocCase("campaign-resume-runs", "campaign.md", ["campaign", "--resume", "c", "--runs", "8"],
            {"c/runs.jsonl": CAMPAIGN_HEADER}),
    DocCase("campaign-address", "campaign.md", ["campaign", "--address", "10.0.0.5:6379", "--out", "c"]),
    DocCase("campaign-no-ray", "campaign.md", ["campaign", "--backend", "ray", "--robot", "panda", "--out", "c"],
            prepare=_no_ray),
]


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
def test_each_message_is_documented_verbatim(case, tmp_path, capfd, monkeypatch):
    line = _run(case, tmp_path, capfd, monkeypatch)
    documented = _documented(case.doc)
    assert any(_matches(doc, text) for doc in documented for text in _produced_text(line)), \
        f"not in docs/{case.doc}: {line}"


def test_every_documented_error_is_a_case(tmp_path_factory, capfd, monkeypatch):
    produced = []
    for case in CASES:
        tmp = tmp_path_factory.mktemp(case.id)
        with monkeypatch.context() as patch:
            produced += _produced_text(_run(case, tmp, capfd, patch))
    for doc in ("scenarios.md", "identification.md", "programs.md", "robots.md", "campaign.md"):
        for line in _documented(doc):
            if line.startswith("replay refused"):
                continue  # produced by the teach scenario's replay: tests/test_replay.py checks it
            assert any(_matches(line, text) for text in produced), f"docs/{doc} shows a message no case produces: {line}"
