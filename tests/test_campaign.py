"""The randomized safety campaign: the drawing, the records, both back ends, streaming,
Ctrl-C, a lost worker and --resume.

One small campaign (4 runs, two robots, 2 processes) is run once on the local pool; every
other way of running it (Ray with 2 CPUs, interrupted and resumed, a worker killed and
resumed, a torn runs.jsonl line) must give the same totals and the same per-run records
(apart from each run's wall time).
"""

import json
import multiprocessing
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cli_harness import default_sigint
from leadthrough.apps.campaign import CampaignStopped, failed, random_scenario, run_campaign, run_one, totals_of
from leadthrough.apps.campaign.draw import (CLEARANCE, MIN_GAP, base_box_distance, capsule_box_distances,
                                            default_robots, model_for, robot_for)
from leadthrough.cli import main

RAY_REQUIRED = os.environ.get("LEADTHROUGH_RAY_TESTS") == "required"  # make test: Ray must be there


def need_ray():
    """Ray from the 'cluster' extra: required under make test, else the Ray tests skip."""
    if RAY_REQUIRED:
        import ray  # noqa: F401 - a missing Ray fails the test
    else:
        pytest.importorskip("ray")


SMALL = dict(runs=4, seed=10, robots=["panda", "ur5"], processes=2, progress=False)
KEYS = ("contacts", "below_clearance", "speed_breaches", "joint_breaches", "off_axis_cycles", "qp_fallbacks",
        "protective_stops", "crashes", "failed_status", "rejected", "runs", "runs_failing")


def records(report: dict) -> list[dict]:
    """The per-run records without their wall time (the one field a machine decides)."""
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in report["results"]]


def jsonl(directory: Path) -> tuple[dict, list[dict]]:
    lines = (directory / "runs.jsonl").read_text().splitlines()
    return json.loads(lines[0]), [json.loads(line) for line in lines[1:]]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("campaign") / "local"
    report = run_campaign(out=out, backend="local", **SMALL)
    return out, report


def test_the_reference_campaign_is_complete_and_consistent(reference):
    out, report = reference
    assert report["status"] == "complete" and report["runs_done"] == 4 and report["runs_pending"] == 0
    assert [r["seed"] for r in report["results"]] == [10, 11, 12, 13]
    # seed s runs robots[s % 2]: 10, 12 on the Panda, 11, 13 on the UR5
    assert [r["robot"] for r in report["results"]] == ["panda", "ur5", "panda", "ur5"]
    assert json.loads((out / "campaign.json").read_text()) == json.loads(json.dumps(report))
    header, lines = jsonl(out)
    assert header["runs"] == 4 and header["seed"] == 10 and header["robots"] == ["panda", "ur5"]
    assert sorted(r["seed"] for r in lines) == [10, 11, 12, 13]  # each seed ran once
    assert sorted(lines, key=lambda r: r["seed"]) == report["results"]
    # totals are the sums of the records, and of the per-robot totals
    t = report["totals"]
    assert t == totals_of(report["results"])
    for key in KEYS:
        assert t[key] == sum(r[key] for r in report["per_robot"].values()), key
    assert report["per_robot"]["panda"]["runs"] == 2 == report["per_robot"]["ur5"]["runs"]
    assert report["failing_seeds"] == [r["seed"] for r in report["results"] if failed(r)]
    failing = sorted(p.name for p in (out / "failing").glob("*.toml")) if (out / "failing").exists() else []
    assert failing == sorted(f"campaign-{s}.toml" for s in report["failing_seeds"])
    session = report["sessions"][-1]
    assert session["backend"] == "local" and session["cores"] == 2 and session["runs"] == 4
    assert session["runs_per_s_per_core"] == pytest.approx(session["runs_per_s"] / 2)


def test_a_run_is_its_seeds_alone(reference):
    _, report = reference
    again = run_one(11, ["panda", "ur5"])
    assert {k: v for k, v in again.items() if k != "wall_time_s"} == records(report)[1]
    assert random_scenario(11, "ur5") == random_scenario(11, "ur5") != random_scenario(12, "ur5")


def _cli(argv, cwd) -> subprocess.CompletedProcess:
    """The CLI in its own process (Ray is never loaded into the test process: a process that
    forks after Ray ran may give children that die, which the lost-worker test would count)."""
    return subprocess.run([sys.executable, "-m", "leadthrough.cli", *argv], cwd=cwd, capture_output=True, text=True,
                          timeout=600)


SMALL_ARGV = ["--runs", "4", "--seed", "10", "--robot", "panda", "--robot", "ur5", "--processes", "2"]


def test_the_ray_backend_gives_the_same_results(reference, tmp_path):
    need_ray()
    _, local = reference
    done = _cli(["campaign", *SMALL_ARGV, "--backend", "ray", "--out", str(tmp_path / "ray"), "--quiet"], tmp_path)
    assert done.returncode == 0 and "Traceback" not in done.stderr, done.stderr[-2000:]
    assert done.stderr == "", done.stderr  # Ray's own messages go to ray.log
    report = json.loads((tmp_path / "ray" / "campaign.json").read_text())
    assert report["sessions"][-1]["backend"] == "ray" and report["sessions"][-1]["cores"] == 2
    assert report["totals"] == local["totals"] and report["per_robot"] == local["per_robot"]
    assert records(report) == records(local)
    assert "Traceback" not in (tmp_path / "ray" / "ray.log").read_text(errors="replace")


def _start(argv, cwd):
    return subprocess.Popen([sys.executable, "-m", "leadthrough.cli", *argv], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, start_new_session=True, preexec_fn=default_sigint)


def _wait_for_runs(out: Path, count: int, proc, timeout: float = 240.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            if len((out / "runs.jsonl").read_text().splitlines()) - 1 >= count:
                return
        except OSError:
            pass
        assert proc.poll() is None, proc.communicate()[1][-2000:]
        time.sleep(0.1)
    raise AssertionError("no run finished in time")


@pytest.mark.parametrize("backend", ["local", "ray"])
def test_ctrl_c_keeps_every_finished_run_and_resume_completes_it(reference, tmp_path, backend):
    """Ctrl-C from a terminal reaches the whole process group (the workers too): exit 130,
    one line, no traceback; campaign.json holds every run of runs.jsonl; --resume runs only
    the seeds not finished and ends with the uninterrupted campaign's results."""
    if backend == "ray":
        need_ray()
    _, full = reference
    out = tmp_path / "c"
    proc = _start(["campaign", *SMALL_ARGV, "--backend", backend, "--out", str(out)], tmp_path)
    _wait_for_runs(out, 1, proc)
    os.killpg(proc.pid, signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    err = stderr.decode(errors="replace")
    assert "Traceback" not in err and stdout == b""
    lines = [line for line in re.split(r"[\r\n]", err) if line.strip() and not line.startswith("campaign:")]
    if backend == "ray" and proc.returncode == 1 and not any(line.startswith("leadthrough") for line in lines):
        # known (docs/campaign.md section 4): the group's SIGINT also ends Ray's local daemons, and
        # Ray's core in the driver may exit(1) while it shuts down, after campaign.json is written;
        # when it aborts on its own gRPC thread it prints its C++ stack itself (no line of ours)
        pass
    else:
        assert proc.returncode == 130, err[-2000:]
        assert len(lines) == 1, lines
    assert proc.returncode != 130 or re.fullmatch(r"leadthrough campaign: interrupted after \d of 4 runs; campaign.json keeps every finished "
                        r"run; continue with: leadthrough campaign --resume .*", lines[0]), lines
    report = json.loads((out / "campaign.json").read_text())
    _, done = jsonl(out)
    assert report["status"] == "interrupted" and 1 <= report["runs_done"] == len(done) < 4
    assert report["results"] == sorted(done, key=lambda r: r["seed"])
    expected = {r["seed"]: r for r in records(full)}
    assert all({k: v for k, v in r.items() if k != "wall_time_s"} == expected[r["seed"]] for r in done)
    finished_before = {r["seed"] for r in done}

    done = _cli(["campaign", "--resume", str(out), "--backend", backend, "--processes", "2", "--quiet"], tmp_path)
    assert done.returncode == 0 and done.stderr == "", done.stderr[-2000:]
    resumed = json.loads((out / "campaign.json").read_text())
    assert resumed["status"] == "complete" and resumed["totals"] == full["totals"]
    assert records(resumed) == records(full)
    _, lines_after = jsonl(out)
    assert sorted(r["seed"] for r in lines_after) == [10, 11, 12, 13]  # no seed ran twice
    assert [s["runs"] for s in resumed["sessions"]] == [len(finished_before), 4 - len(finished_before)]


def test_a_lost_worker_stops_the_campaign_and_resume_completes_it(reference, tmp_path):
    _, full = reference
    out = tmp_path / "c"
    killed = []

    def kill_a_worker(record):
        if not killed:
            workers = multiprocessing.active_children()
            assert workers
            os.kill(workers[0].pid, signal.SIGKILL)
            killed.append(workers[0].pid)

    with pytest.raises(CampaignStopped) as stopped:
        run_campaign(out=out, backend="local", on_record=kill_a_worker, **SMALL)
    assert stopped.value.reason == "workers_lost"
    assert "a worker process died" in str(stopped.value)
    report = json.loads((out / "campaign.json").read_text())
    _, done = jsonl(out)
    assert report["status"] == "incomplete" and report["runs_done"] == len(done) >= 1
    report = run_campaign(resume=out, processes=2, progress=False)
    assert report["totals"] == full["totals"] and records(report) == records(full)


def test_resume_runs_a_torn_line_again(reference, tmp_path):
    """A line cut short (the writing process died mid-line) is dropped and its run run again;
    the complete lines are kept as they are."""
    src, full = reference
    out = tmp_path / "c"
    shutil.copytree(src, out)
    (out / "campaign.json").unlink()
    lines = (out / "runs.jsonl").read_text().splitlines(keepends=True)
    kept = lines[:3]  # header + 2 runs
    (out / "runs.jsonl").write_text("".join(kept) + lines[3][: len(lines[3]) // 2])
    report = run_campaign(resume=out, processes=1, progress=False)
    assert report["totals"] == full["totals"] and records(report) == records(full)
    text = (out / "runs.jsonl").read_text()
    assert text.startswith("".join(kept)) and len(text.splitlines()) == 5
    assert report["sessions"][-1]["runs"] == 2


def test_a_new_campaign_never_replaces_a_campaign(reference, tmp_path, capfd):
    src, _ = reference
    out = tmp_path / "c"
    shutil.copytree(src, out)
    before = (out / "runs.jsonl").read_text()
    assert main(["campaign", "--runs", "2", "--out", str(out), "--quiet"]) == 2
    err = capfd.readouterr().err
    assert err.strip().count("\n") == 0 and "holds a campaign already" in err and f"--resume {out}" in err
    assert (out / "runs.jsonl").read_text() == before
    # resuming a complete campaign runs nothing and rewrites the same report
    assert main(["campaign", "--resume", str(out), "--quiet"]) == 0
    assert (out / "runs.jsonl").read_text() == before


def test_the_cli_end_to_end_serial(tmp_path, capfd):
    out = tmp_path / "campaign"
    assert main(["campaign", "--runs", "2", "--seed", "5", "--robot", "panda", "--processes", "1", "--out", str(out),
                 "--quiet"]) == 0
    printed = capfd.readouterr().out
    assert re.search(r"^2 runs \(2 in this session\) in \d+ s on 1 cores \(local, [\d.]+ runs/s/core\): contacts \d+",
                     printed), printed
    assert re.search(r"^  panda: 2 runs, contacts \d+, below clearance \d+, speed \d+, joint \d+, off-axis \d+",
                     printed, re.M), printed
    report = json.loads((out / "campaign.json").read_text())
    assert [r["seed"] for r in report["results"]] == [5, 6] and report["robots"] == ["panda"]
    assert {r["robot"] for r in report["results"]} == {"panda"}


def test_robots_are_shared_round_robin_and_pushes_aim_at_the_boxes():
    robots = default_robots()
    assert len(robots) >= 8 and {"panda", "ur5", "ur10", "xarm7", "z1", "kinova"} <= set(robots)
    assert [robot_for(s, robots) for s in range(len(robots))] == robots
    toward = along = 0
    for robot in robots:
        model = model_for(robot)
        for seed in range(robots.index(robot), 12 * len(robots), len(robots)):
            table = random_scenario(seed, robot)
            assert table["robot"]["model"] == robot
            q0 = np.array(table["robot"]["q0"])
            assert np.all(q0 >= model.q_min) and np.all(q0 <= model.q_max)
            tcp = model.tcp_pose(q0).position
            for obstacle in table["obstacles"]:
                box = obstacle["box"]
                d = capsule_box_distances(model, q0, np.array(box["center"]), np.array(box["size"]))
                assert d.min() > CLEARANCE + MIN_GAP - 1e-3, (robot, seed, d.min())
            for seg in table["operator"]:
                if "force" not in seg:
                    continue
                f = np.array(seg["force"])
                axis = int(np.argmax(np.abs(f)))
                for obstacle in table["obstacles"]:
                    c, s = np.array(obstacle["box"]["center"]), np.array(obstacle["box"]["size"])
                    v = np.clip(tcp, c - s / 2, c + s / 2) - tcp
                    normal = int(np.argmax(np.abs(v)))
                    if axis == normal and np.sign(f[axis]) == np.sign(v[normal]):
                        toward += 1
                    elif axis != normal and np.linalg.norm(v) < 0.25:
                        along += 1
    assert toward >= 20 and along >= 20, (toward, along)


TIAGO = Path(__file__).parent / "data" / "robots" / "tiago_arm.toml"


def test_drawn_boxes_keep_the_clearance_from_a_large_fixed_base():
    """TIAGo's mobile base and torso are welded to the world, right beside the arm: a box drawn
    there would start inside the clearance (every cycle below it) or overlap the base (the
    scenario refused). Every drawn box keeps the clearance from the base, and the distance the
    draw uses is the simulated robot's (MuJoCo on the plant's geometry, within 1e-5 m)."""
    import mujoco

    from leadthrough.scenario import scenario_from_dict
    from leadthrough.sim.plant import Plant, PlantConfig

    robot = str(TIAGO.resolve())
    model = model_for(robot)
    assert model.base_bodies  # the base, the torso, the antennas ...
    boxes = 0
    for seed in range(12):
        table = random_scenario(seed, robot)
        scenario = scenario_from_dict(table)
        if not scenario.obstacles:
            continue
        plant = Plant(model, PlantConfig(), scenario.obstacles)
        m, d = plant.mj_model, plant.mj_data
        plant.reset(np.array(table["robot"]["q0"]))
        mujoco.mj_kinematics(m, d)
        base_geoms = [g for g in range(m.ngeom) if m.geom_contype[g] == 1 and m.body_weldid[m.geom_bodyid[g]] == 0]
        fromto = np.zeros(6)
        for i, obstacle in enumerate(table["obstacles"]):
            og = m.geom(f"obstacle_{i}").id
            truth = min(mujoco.mj_geomDistance(m, d, g, og, 10.0, fromto) for g in base_geoms)
            center, size = np.array(obstacle["box"]["center"]), np.array(obstacle["box"]["size"])
            drawn = base_box_distance(model, center, size)
            assert drawn == pytest.approx(truth, abs=1e-5), (seed, i)
            assert truth > CLEARANCE, (seed, i, truth)
            boxes += 1
    assert boxes >= 10
