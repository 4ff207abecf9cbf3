"""The MuJoCo model of a robot and its obstacles, from the same URDF the controller reads.

MuJoCo cannot follow ``package://`` paths, cannot read ``.dae`` meshes and fuses fixed links,
so :func:`urdf_for_mujoco` rewrites a copy: mesh paths made absolute, visual elements dropped
(the simulator needs collision geometry only), locked joints made fixed, a non-physical
inertia of a link welded to the world dropped (it acts on nothing, and MuJoCo refuses it), and the
``<mujoco><compiler fusestatic="false"/></mujoco>`` hint added. :func:`build_mujoco` compiles
it with one joint actuator per joint (the servo's torque) and the obstacles as geoms, so
contacts are counted by the physics, not by the controller's own geometry.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np

from ..errors import RobotModelError
from ..robot.model import RobotModel, inertial_physical
from ..robot.urdf_tree import joint_tree, static_links
from .meshes import mesh_to_obj

MUJOCO_MESH_FORMATS = (".stl", ".obj", ".msh")
POINT_OBSTACLE_RADIUS = 1e-3  # [m] a point obstacle is a tiny sphere; distances add it back


def build_mujoco(model: RobotModel, dt: float, obstacles=()) -> tuple[mujoco.MjModel, mujoco.MjData, list[str]]:
    """(MjModel, MjData, obstacle geom names) of ``model``'s robot at the time step dt [s]."""
    xml = urdf_for_mujoco(model.spec.urdf_text, model.spec.locked_joints, mesh_converter=mesh_to_obj)
    try:
        spec = mujoco.MjSpec.from_string(xml)
    except ValueError as exc:
        raise RobotModelError(f"MuJoCo cannot read {model.urdf_path.name}: {_first_line(exc)}") from None
    spec.option.timestep = dt
    # Semi-implicit Euler: MuJoCo integrates joint damping implicitly in it, and it is the
    # cheapest step; the servo is explicit at the plant rate anyway.
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
    for geom in spec.geoms:  # robot geoms touch obstacles only, never each other
        geom.contype = 1
        geom.conaffinity = 0
    names = [_add_obstacle_geom(spec, obstacle, f"obstacle_{i}") for i, obstacle in enumerate(obstacles)]
    for name, tau_max in zip(model.joint_names, model.tau_max):
        # MuJoCo reads the URDF's effort as the joint's actuator force range; the robot file's
        # effort_limits may differ from it, and the servo already clips at the model's
        joint = spec.joint(name)
        joint.actfrclimited = mujoco.mjtLimited.mjLIMITED_TRUE
        joint.actfrcrange = [-float(tau_max), float(tau_max)]
        act = spec.add_actuator()
        act.name = f"servo_{name}"
        act.target = name
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
    try:
        try:
            m = spec.compile()
        except ValueError as exc:
            if "volume is too small" not in str(exc):
                raise
            # the links' masses come from their <inertial> (inertiafromgeom is off), yet MuJoCo
            # still computes each mesh's volume and refuses a flat one (Alex's finger nubs); as
            # a shell it has an area instead. Only then: a mesh's inertia also sets the frame
            # MuJoCo stores its vertices in, and other robots keep their bits.
            for mesh in spec.meshes:
                mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
            m = spec.compile()
    except ValueError as exc:
        raise RobotModelError(f"MuJoCo cannot build the simulated {model.name} from "
                              f"{model.urdf_path.name}: {_first_line(exc)}") from None
    return m, mujoco.MjData(m), names


def _first_line(exc: Exception) -> str:
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    text = "; ".join(lines[:2]) or type(exc).__name__
    return text.removeprefix("Error: ")


def urdf_for_mujoco(urdf_text: str, locked_joints: tuple[str, ...], mesh_converter=None) -> str:
    """URDF text MuJoCo can compile to the same kinematic tree as the Pinocchio model.

    ``urdf_text``: the robot spec's XML (collision mesh paths already absolute).
    ``mesh_converter(path) -> Path`` turns a collision mesh MuJoCo cannot read (``.dae``...)
    into one it can; without it such meshes raise.
    """
    root = ET.fromstring(urdf_text)
    static = static_links(joint_tree(root), locked_joints)
    for link in root.iter("link"):
        for visual in list(link.findall("visual")):
            link.remove(visual)
        if link.get("name") in static:  # welded to the world: a bad inertia acts on nothing
            for inertial in list(link.findall("inertial")):
                if not inertial_physical(inertial):
                    link.remove(inertial)
    for joint in root.iter("joint"):
        if joint.get("name") in locked_joints:
            joint.set("type", "fixed")
            for tag in ("limit", "dynamics", "axis", "mimic", "safety_controller", "calibration"):
                for el in list(joint.findall(tag)):
                    joint.remove(el)
    for mesh in root.iter("mesh"):
        path = Path(mesh.get("filename", ""))
        if path.suffix.lower() not in MUJOCO_MESH_FORMATS:
            if mesh_converter is None:
                raise RobotModelError(f"collision mesh {path.name} has a format MuJoCo cannot read")
            path = mesh_converter(path)
        mesh.set("filename", str(path))
    for old in list(root.findall("mujoco")):
        root.remove(old)
    hint = ET.SubElement(root, "mujoco")
    compiler = ET.SubElement(hint, "compiler")
    compiler.set("fusestatic", "false")
    compiler.set("discardvisual", "false")
    compiler.set("strippath", "false")
    compiler.set("balanceinertia", "false")
    # a link without <inertial> has no mass, as in Pinocchio (MuJoCo would make one up from
    # its collision geometry, and the plant would differ from the model)
    compiler.set("inertiafromgeom", "false")
    return ET.tostring(root, encoding="unicode")


def obstacle_kind(obstacle) -> str:
    kind = getattr(obstacle, "kind", None)
    if kind is not None:
        return kind
    if hasattr(obstacle, "size"):
        return "box"
    if hasattr(obstacle, "point"):
        return "point"
    return "hull"


def _add_obstacle_geom(spec, obstacle, name: str) -> str:
    geom = spec.worldbody.add_geom()
    geom.name = name
    geom.contype = 0
    geom.conaffinity = 1
    geom.rgba = [0.9, 0.9, 0.9, 1.0]
    kind = obstacle_kind(obstacle)
    if kind == "box":
        geom.type = mujoco.mjtGeom.mjGEOM_BOX
        geom.size = 0.5 * np.asarray(obstacle.size, dtype=float)
        geom.pos = np.asarray(obstacle.center, dtype=float)
        rotation = np.asarray(getattr(obstacle, "rotation", np.eye(3)), dtype=float)
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, rotation.reshape(-1))
        geom.quat = quat
    elif kind == "point":
        geom.type = mujoco.mjtGeom.mjGEOM_SPHERE
        geom.size = [POINT_OBSTACLE_RADIUS, 0.0, 0.0]
        geom.pos = np.asarray(obstacle.point, dtype=float)
    else:
        mesh = spec.add_mesh()
        mesh.name = f"{name}_mesh"
        mesh.uservert = np.asarray(obstacle.vertices, dtype=float).reshape(-1)
        geom.type = mujoco.mjtGeom.mjGEOM_MESH
        geom.meshname = mesh.name
    return name
