"""Shared fixtures: robot models are built once per test session (URDF + meshes take ~0.3 s).

``make test`` runs the suite in two parts: everything not marked ``serial`` on two pytest-xdist
workers (one module per worker at a time), then the ``serial`` modules alone. Serial are the
modules that keep time with the wall clock: real-time loops, the browser, the robot servers,
Ctrl-C timing and Ray's own use of the cores; a second worker beside them would make them late.
"""

from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings

# no per-example deadline: a loaded CI machine (or a second worker) must not fail a property
settings.register_profile("leadthrough", deadline=None)
settings.load_profile("leadthrough")

SERIAL_MODULES = frozenset({
    "test_pendant_app", "test_pendant_franka", "test_pendant_command", "test_pendant_session",
    "test_drivers_egm", "test_drivers_franka", "test_cli_interrupt", "test_campaign", "test_loop_clock"})


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.module.__name__.rsplit(".", 1)[-1] in SERIAL_MODULES:
            item.add_marker(pytest.mark.serial)

from leadthrough.robot import RobotModel
from leadthrough.io.robot_files import load_robot, robot_from_urdf

DATA = Path(__file__).parent / "data"
MY_ARM_URDF = DATA / "my_arm_description" / "urdf" / "my_arm.urdf"
# the user arms' robot files (not bundled) that lead-through takes (romeo_left.toml is refused)
USER_ARMS = tuple(str(DATA / "robots" / f) for f in ("tiago_arm.toml", "tiago_pro_left.toml", "pr2_left.toml",
                                                     "g1_left.toml", "centauro_left.toml", "alex_left.toml"))


@pytest.fixture(scope="session")
def panda() -> RobotModel:
    return load_robot("panda")


@pytest.fixture(scope="session")
def ur5() -> RobotModel:
    return load_robot("ur5")


@pytest.fixture(scope="session")
def my_arm() -> RobotModel:
    return robot_from_urdf(MY_ARM_URDF, tcp="tool", locked_joints=["gripper_joint"],
                                acceleration_limits=5.0)


@pytest.fixture(scope="session", params=["panda", "ur5", "my_arm"])
def any_robot(request) -> RobotModel:
    return request.getfixturevalue(request.param)


def random_configurations(model: RobotModel, count: int, seed: int = 0) -> np.ndarray:
    """Joint positions uniformly inside the limits (continuous joints in [-pi, pi])."""
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(model.q_min), model.q_min, -np.pi)
    hi = np.where(np.isfinite(model.q_max), model.q_max, np.pi)
    return rng.uniform(lo, hi, size=(count, model.n))


def plant_period_calls(monkeypatch, plant: str) -> list:
    """Choose the simulated robot's plant period ("compiled" or "python") and count the
    compiled period's calls: the returned list grows by one per NativePeriod.run."""
    from leadthrough.sim.native_period import NativePeriod

    if plant == "python":
        monkeypatch.setenv("LEADTHROUGH_PYTHON_PLANT", "1")
    calls = []
    original = NativePeriod.run

    def counted(self):
        calls.append(1)
        return original(self)

    monkeypatch.setattr(NativePeriod, "run", counted)
    return calls
