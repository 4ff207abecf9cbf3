"""``controller.friction = "identified"``: identify the scenario's own plant first, once.

The friction coefficients and the inertial correction are identified (friction + inertia,
see docs/identification.md) from an excitation trajectory on a plant with the scenario's
truth, and cached by a hash of that truth, so a scenario identifies on its first run only.
Cache: ``$LEADTHROUGH_CACHE`` or ``~/.cache/leadthrough``.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from ..estimation.excitation import ExcitationConfig, FourierExcitation
from ..estimation.identification import IdentificationConfig, identify, preprocess
from ..estimation.inertia import InertialParameters, apply_inertial_parameters
from ..sim.record import record_trajectory
from ..robot.friction import FrictionParameters
from ..robot.model import RobotModel
from ..sim.plant import SIMULATION_VERSION, Plant, PlantConfig
from ..io.friction_file import load_friction, save_friction
from ..io.inertia_file import load_inertia, save_inertia


def cache_root() -> Path:
    return Path(os.environ.get("LEADTHROUGH_CACHE", Path.home() / ".cache" / "leadthrough"))


def truth_key(model: RobotModel, pcfg: PlantConfig) -> str:
    truth = {k: (np.asarray(v).tolist() if isinstance(v, np.ndarray) else v) for k, v in asdict(pcfg).items()}
    text = json.dumps({"robot": model.name, "urdf": str(model.urdf_path), "n": model.n,
                       "armature": model.armature.tolist(), "truth": truth,
                       "simulation": SIMULATION_VERSION, "version": 3},
                      sort_keys=True, default=str)
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def identified_parameters(model: RobotModel, pcfg: PlantConfig, *, progress: bool = False,
                          cache: Path | None = None) -> tuple[FrictionParameters, RobotModel, Path]:
    """(friction, model with identified inertias, cache directory) for this plant truth."""
    directory = (cache or cache_root()) / "identified" / truth_key(model, pcfg)
    friction_path = directory / "friction.toml"
    inertia_path = directory / "inertia.toml"
    if friction_path.is_file() and inertia_path.is_file():
        friction = load_friction(friction_path, n=model.n)
        inertia = load_inertia(inertia_path, model)
        return friction, apply_inertial_parameters(model, inertia), directory
    plant = Plant(model, pcfg)
    excitation = ExcitationConfig(seed=pcfg.seed)
    log = record_trajectory(plant, FourierExcitation(model, excitation), progress=progress,
                            desc="identification (first run of this plant)")
    config = IdentificationConfig(method="friction+inertia")
    config = replace(config, filter=replace(config.filter, torque_delay=0.5 / pcfg.rate_hz))
    data = preprocess(log, config.filter, "identification trajectory", config.velocity_eps)
    result = identify(model, data, config)
    directory.mkdir(parents=True, exist_ok=True)
    save_friction(result.friction, friction_path, joint_names=model.joint_names, robot=model.name,
                         method="friction+inertia")
    save_inertia(result.inertia, inertia_path, robot=model.name)
    return result.friction, result.model(model), directory
