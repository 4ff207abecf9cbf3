"""``leadthrough run``'s outputs: a run owns its directory, writes it all at once, keeps what
is complete on Ctrl-C, says what it removed, what it did not store, and fails (exit 1) on an
unstable simulation."""

import json

import numpy as np
import pytest

from cli_harness import assert_one_line, run_inprocess
from leadthrough.apps.run import write_run
from leadthrough.errors import ConfigError
from leadthrough.io.output_dir import MANIFEST, write_manifest
from leadthrough.scenario.runner import run_scenario
from leadthrough.scenario.schema import scenario_from_dict

SHORT = {"name": "short", "duration": 0.3, "controller": {"friction": "nominal"},
         "operator": [{"from": 0.05, "to": 0.25, "force": [10.0, 0.0, 0.0]}]}


def _earlier_result(out):
    out.mkdir(exist_ok=True)
    names = ("metrics.json", "log.csv", "program.toml", "program.mod", "replay.json", "distance.png", "speed.png")
    for name in names:
        (out / name).write_text("earlier\n")
    write_manifest(out, {name: {"command": "run"} for name in names})
    (out / "notes.txt").write_text("the user's")


def _write(tmp_path, text):
    path = tmp_path / "s.toml"
    import tomli_w

    path.write_text(tomli_w.dumps(text))
    return path


def test_ctrl_c_while_drawing_keeps_the_complete_files_and_nothing_of_before(tmp_path, panda, monkeypatch):
    from leadthrough.report import figures

    out = tmp_path / "out"
    _earlier_result(out)
    result = run_scenario(scenario_from_dict(SHORT), model=panda)

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(figures, "speed_norms", interrupted)
    outputs = write_run(result, out)
    assert outputs.interrupted and outputs.figures_skipped
    assert sorted(p.name for p in outputs.files) == ["log.csv", "metrics.json", "translation.png"]
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "log.csv", "metrics.json", "notes.txt",
                                                     "translation.png"]
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["cycles"] == 75 and len((out / "log.csv").read_text().splitlines()) == 76


def test_a_run_replaces_an_earlier_result_and_says_which_files(tmp_path, capfd):
    out = tmp_path / "out"
    _earlier_result(out)
    result = run_inprocess(["run", str(_write(tmp_path, SHORT)), "--out", str(out), "--quiet"], capfd)
    assert result.code == 0 and result.err == ""
    assert ("removed distance.png, program.mod, program.toml, replay.json (written there by an earlier command; "
            "this run replaces them)") in result.out
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "log.csv", "metrics.json", "notes.txt", "speed.png",
                                                     "timing.png", "translation.png"]


def test_out_is_checked_before_the_simulation(tmp_path, capfd, monkeypatch):
    import leadthrough.scenario as scenario_package

    def must_not_run(*args, **kwargs):
        raise AssertionError("the simulation ran before --out was checked")

    monkeypatch.setattr(scenario_package, "run_scenario", must_not_run)
    (tmp_path / "file").write_text("x")
    result = run_inprocess(["run", str(_write(tmp_path, SHORT)), "--out", str(tmp_path / "file" / "o")], capfd)
    assert_one_line(result, "run", 2, r"--out = '.*file/o': cannot be created: '.*file' is a file$")


def test_a_store_that_is_never_honoured_says_so(tmp_path, capfd):
    """Pressed while the arm moves until the end: the pose is never stored, and the console says why."""
    data = dict(SHORT, operator=[{"from": 0.0, "to": 0.3, "force": [15.0, 0.0, 0.0], "ramp": 0.0}],
                store=[{"at": 0.2, "name": "moving"}])
    result = run_inprocess(["run", str(_write(tmp_path, data)), "--out", str(tmp_path / "o"), "--quiet",
                            "--no-figures"], capfd)
    assert result.code == 0
    assert "not stored: [[store]] 'moving' (at 0.2 s): the robot never came to rest after it" in result.out
    assert not (tmp_path / "o" / "program.toml").exists()


def test_an_unstable_simulation_fails_the_run_in_one_line(tmp_path, capfd, monkeypatch):
    """The scenario ranges refuse a 1e9 N push; a simulator that blows up all the same (here
    the push is forced past them) ends the run: exit 1, one line, metrics.json says so."""
    from leadthrough.sim.hand import ScriptedOperator

    original = ScriptedOperator.at

    def at(self, t, tcp):
        wrench = original(self, t, tcp)
        if t > 0.05:
            wrench[:] = [1e9, 0.0, 0.0, 0.0, 0.0, 0.0]
        return wrench

    monkeypatch.setattr(ScriptedOperator, "at", at)
    monkeypatch.chdir(tmp_path)
    result = run_inprocess(["run", str(_write(tmp_path, SHORT)), "--out", str(tmp_path / "o"), "--quiet"], capfd)
    line = assert_one_line(result, "run", 1, r"^leadthrough run: failed: the simulation became unstable at t = "
                                             r"0.0\d+ s: .*; wrote metrics.json, log.csv, .* to .*o "
                                             r"\(status 'robot_error'\)$", kind="failed")
    assert result.out == "" and line
    metrics = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert metrics["status"] == "robot_error" and metrics["error"].startswith("the simulation became unstable")
    assert metrics["cycles"] < 75 and metrics["tcp_speed_max"] < 1.0  # nothing after the blow-up is a result
    assert [e["kind"] for e in metrics["events"] if e["kind"] in ("simulation_unstable", "robot_error")] == \
        ["simulation_unstable", "robot_error"]
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


@pytest.mark.parametrize("plant", ["compiled", "python"])
def test_a_mujoco_error_in_a_period_fails_the_run_in_one_line(plant, tmp_path, capfd, monkeypatch):
    """MuJoCo reports an error inside mj_step through mju_error, whose default handler prints
    it and ends the process; a control callback that raises is reported that way. Either
    plant period (compiled or the Python loop) turns it into the robot's fault: the run ends
    as a robot error in one line with its files written, at the period it happened in."""
    import mujoco

    from conftest import plant_period_calls
    from leadthrough.sim.sim_robot import SimRobot

    calls = plant_period_calls(monkeypatch, plant)

    def control(m, d):
        if d.time > 0.1:
            raise ValueError("the test's control callback failed")

    start = SimRobot.start

    def start_then_fail_later(self):  # (MuJoCo's compiler would call it too)
        first = start(self)
        mujoco.set_mjcb_control(control)
        return first

    monkeypatch.setattr(SimRobot, "start", start_then_fail_later)
    try:
        result = run_inprocess(["run", str(_write(tmp_path, SHORT)), "--out", str(tmp_path / "o"), "--quiet"], capfd)
    finally:
        mujoco.set_mjcb_control(None)
    assert (len(calls) > 0) == (plant == "compiled")
    assert_one_line(result, "run", 1, r"^leadthrough run: failed: the simulation failed at t = 0.1 s: ValueError: "
                                      r"the test's control callback failed; wrote metrics.json, log.csv, .* to .*o "
                                      r"\(status 'robot_error'\)$", kind="failed")
    metrics = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert metrics["status"] == "robot_error"
    assert metrics["cycles"] == 26  # the 26th period (0.1 s to 0.104 s) failed; the loop stopped there
    assert [e["kind"] for e in metrics["events"] if e["kind"] in ("simulation_unstable", "robot_error")] == \
        ["simulation_unstable", "robot_error"]


def test_capsules_inside_the_clearance_at_the_start_are_reported_not_refused(panda):
    """The contract's example starts with panda_link5's capsule 12 mm from its pillar while
    the arm itself is 72 mm away: allowed, and noted (capsules); with the convex geometry
    (the default: the arm's own hulls) nothing is inside the clearance, so no note."""
    pillar = [{"box": {"center": [0.45, 0.25, 0.3], "size": [0.1, 0.1, 0.6]}}]
    data = dict(SHORT, obstacles=pillar, controller=dict(SHORT["controller"], link_geometry="capsules"))
    result = run_scenario(scenario_from_dict(data), model=panda)
    assert result.metrics["status"] == "ok"
    assert len(result.notes) == 1 and result.metrics["notes"] == result.notes
    assert result.notes[0].startswith("obstacles[0] is 12.4 mm from link panda_link5's capsule at the start pose")
    assert np.isfinite(result.metrics["min_obstacle_distance"])
    convex = run_scenario(scenario_from_dict(dict(SHORT, obstacles=pillar)), model=panda)
    assert convex.metrics["status"] == "ok" and convex.notes == [] and convex.metrics["notes"] == []
    assert convex.metrics["model_min_obstacle_distance"] > 0.05


def test_the_start_pose_check_measures_the_controllers_geometry(panda):
    """Without a simulated robot the controller's own bodies are checked: the pillar is
    12.4 mm from panda_link5's capsule and farther from its convex geometry (72 mm from the
    arm), so a clearance between the two notes the one and not the other; an overlap of the
    convex geometry is refused."""
    from leadthrough.motion.obstacles import BoxObstacle
    from leadthrough.scenario.start_pose import check_start_pose

    q0 = panda.home
    pillar = (BoxObstacle([0.45, 0.25, 0.3], [0.1, 0.1, 0.6]),)
    capsule = check_start_pose(panda, q0, pillar, 0.05, geometry="capsules")
    assert len(capsule) == 1 and "panda_link5's capsule" in capsule[0]
    assert check_start_pose(panda, q0, pillar, 0.05, geometry="convex") == []
    convex = check_start_pose(panda, q0, pillar, 0.1, geometry="convex")
    assert len(convex) == 1 and "convex geometry at the start pose" in convex[0]
    with pytest.raises(ConfigError, match=r"overlaps link panda_hand's convex geometry by 17.\d mm"):
        check_start_pose(panda, q0, (BoxObstacle([0.48, 0.0, 0.4028], [0.05, 0.05, 0.05]),), 0.05,
                         geometry="convex")
