"""The scenarios behind the golden traces: short pieces of the paper's experiments (their
first seconds: the first axis taken and moved, obstacle rows active, plain mode) and a
fault-injection run, each on the nominal friction so no identification is needed.

Every case runs the Python back end (``controller.backend = "python"``, not the default
"native"): the golden traces are the Python blocks' outputs, the reference specification the
compiled core is checked against (tests/test_native_*.py)."""

from __future__ import annotations

import tomllib
from pathlib import Path

from leadthrough.scenario.schema import scenario_from_dict

SCENARIOS = Path(__file__).parents[2] / "scenarios"
CASES = {
    "exp1": ("exp1.toml", 2.4),   # the -X push: vote, take the axis, move 0.25 m, brake
    "exp1_rotation": ("exp1.toml", None),
    "exp3": ("exp3.toml", 2.0),   # the goal pull past the box: obstacle rows in every cycle (capsules)
    "exp3_convex": ("exp3.toml", 2.0),  # the same on the links' convex geometry (the default)
    "exp4": ("exp4.toml", 2.0),   # plain mode
    "faults": (None, 2.0),
}
FAULTS = {
    "name": "faults", "duration": 2.0, "controller": {"friction": "nominal", "backend": "python"},
    "operator": [{"from": 0.2, "to": 2.0, "force": [12.0, 3.0, -2.0]}],
    "faults": [{"at": 0.8, "kind": "nan", "signal": "tau", "joint": 2, "cycles": 2},
               {"at": 1.0, "kind": "drop", "cycles": 3},
               {"at": 1.2, "kind": "stale", "cycles": 2},
               {"at": 1.4, "kind": "spike", "signal": "qd", "joint": 5, "cycles": 1, "magnitude": 0.5},
               {"at": 1.6, "kind": "overrun", "cycles": 4, "magnitude": 0.01}],
}


def scenario_of(name: str):
    file, duration = CASES[name]
    if file is None:
        return scenario_from_dict(FAULTS)  # FAULTS sets backend = "python"
    data = tomllib.loads((SCENARIOS / file).read_text())
    if name == "exp1_rotation":  # the first rotation segment alone, from rest at the start pose
        rotation = [s for s in data["operator"] if s.get("orientation")][0]
        shift = rotation["from"] - 0.3
        data["operator"] = [{**rotation, "from": 0.3, "to": rotation["to"] - shift}]
        duration = data["operator"][0]["to"] + 0.5
    data["duration"] = duration
    data["operator"] = [s for s in data["operator"] if s["from"] < duration]
    for s in data["operator"]:
        s["to"] = min(s["to"], duration)
    data.setdefault("controller", {})["friction"] = "nominal"
    data["controller"]["backend"] = "python"  # the reference specification (module docstring)
    if name == "exp3":  # the trace from before the convex link geometry (issue 14): capsules, pinned
        data["controller"]["link_geometry"] = "capsules"
    return scenario_from_dict(data, base_dir=SCENARIOS)
