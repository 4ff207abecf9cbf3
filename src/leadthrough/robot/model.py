"""RobotModel: the controller's model of the arm, built on Pinocchio (paper Sec. 2).

    B(q) qdd + C(q, qd) qd + G(q) + F(qd) = tau + tau_ext                      (1)

All dynamics and kinematics come from Pinocchio; motor inertias enter as its armature.
Joint coordinates ``q`` are one angle [rad] (or length [m]) per degree of freedom: for a
continuous joint Pinocchio stores (cos, sin), which :meth:`configuration` builds, so every
public method takes and returns vectors of size ``n`` (= Pinocchio's nv).
Jacobians are base-frame aligned (Pinocchio's LOCAL_WORLD_ALIGNED): rows 0-2 the linear
velocity of the point, rows 3-5 the angular velocity, both in base-frame axes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin

from ..errors import ConfigError, RobotModelError, choices_text
from .. import _checks
from .capsules import Capsule, fit_capsule, geometry_spheres
from .convex import ConvexBody, base_bodies, convex_bodies
from .friction import FrictionParameters
from .urdf_tree import joint_tree, static_links
from .spec import DEFAULT_ACCELERATION_LIMIT, DEFAULT_ARMATURE_ACCELERATION, RobotSpec

# an arm must hold itself at its home pose within this share of every joint's effort limit
HOLDING_SHARE = 0.75
# a home's TCP Jacobian keeps its smallest singular value above this: twice the observer's
# default singular_eps (estimation.observer.DEFAULT_SINGULAR_EPS), below which the wrench
# estimate is damped and the state machine takes no axis
HOME_SINGULAR_MIN = 0.08
# a normal push at the tool, the largest the campaign's operator gives: a force [N] or a torque [N m]
NORMAL_PUSH_FORCE, NORMAL_PUSH_TORQUE = 22.0, 1.6

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

_REVOLUTE = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")
_CONTINUOUS = ("JointModelRUBX", "JointModelRUBY", "JointModelRUBZ",
               "JointModelRevoluteUnboundedUnaligned")
_PRISMATIC = ("JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned")


@dataclass(frozen=True)
class Pose:
    """A rigid pose: ``position`` [m] (3,) and ``rotation`` (3, 3), both in the base frame."""

    position: np.ndarray
    rotation: np.ndarray

    def as_matrix(self) -> np.ndarray:
        out = np.eye(4)
        out[:3, :3] = self.rotation
        out[:3, 3] = self.position
        return out


def _inertia_tensor(el) -> np.ndarray:
    """The symmetric 3x3 tensor of a URDF <inertia> element [kg m^2]."""
    get = lambda key: float(el.get(key, "0"))  # noqa: E731
    xx, xy, xz, yy, yz, zz = (get(k) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"))
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def inertia_moments_physical(tensor: np.ndarray) -> bool:
    """Principal moments >= 0 that satisfy A + B >= C (a rigid body), to rounding."""
    moments = np.linalg.eigvalsh(tensor)
    scale = float(np.max(np.abs(moments)))
    return not (moments[0] < -1e-9 * scale or moments[0] + moments[1] < moments[2] - 1e-6 * scale)


def inertial_physical(inertial) -> bool:
    """A URDF <inertial> element MuJoCo and Pinocchio can take: a finite mass >= 0 and a
    physical inertia tensor (numbers that do not parse are not)."""
    mass_el, inertia_el = inertial.find("mass"), inertial.find("inertia")
    try:
        mass = float(mass_el.get("value")) if mass_el is not None else 0.0
        tensor = np.zeros((3, 3)) if inertia_el is None else _inertia_tensor(inertia_el)
    except (TypeError, ValueError):
        return False
    if not np.isfinite(mass) or mass < 0.0 or not np.all(np.isfinite(tensor)):
        return False
    return not tensor.any() or inertia_moments_physical(tensor)


class _SharedCache:
    """A value built on first use and shared by copies of its owner (``copy.deepcopy`` of a
    model keeps its geometry: coal's containers cannot be copied, and need not be)."""

    def __init__(self):
        self.value = None

    def __deepcopy__(self, memo):
        return self


class RobotModel:
    """The arm's rigid-body model with its limits, friction, TCP and link capsules.

    Build it from a :class:`RobotSpec`; from a bundled name, a robot file or a URDF with
    ``leadthrough.io.load_robot("panda")``, ``load_robot("my_arm.toml")`` or
    ``robot_from_urdf(path, tcp=...)``.

    Attributes (all per joint, size ``n``):
        q_min, q_max: [rad] position limits (+-inf for continuous joints).
        qd_max: [rad/s] velocity limits.  qdd_max: [rad/s^2] acceleration limits.
        tau_max: [N m] effort limits.     armature: [kg m^2] reflected motor inertia (the
            robot file's, or effort limit / 150 rad/s^2 for a geared joint: robot/spec.py).
        friction: the a-priori ("nominal") friction of the robot file (zero if none).
        capsules: one :class:`Capsule` per moving link with collision geometry.
    """

    def __init__(self, spec: RobotSpec):
        self.spec = spec
        self.name = spec.name
        self.urdf_path = Path(spec.urdf)
        try:
            root = ET.fromstring(spec.urdf_text)
        except ET.ParseError as exc:
            raise RobotModelError(f"URDF {self.urdf_path.name} is not valid XML: {exc}") from None
        self._joint_tree = joint_tree(root)
        try:
            full = pin.buildModelFromXML(spec.urdf_text)
        except (RuntimeError, ValueError) as exc:
            raise RobotModelError(f"Pinocchio cannot read {self.urdf_path}: {exc}") from None
        movable = [name for name in full.names[1:]]
        lock_ids = []
        for joint in spec.locked_joints:
            if joint not in movable:
                raise RobotModelError(f"locked joint {joint!r} is not a movable joint of "
                                      f"{self.urdf_path.name}; movable joints are {choices_text(movable)}")
            lock_ids.append(full.getJointId(joint))
        self.package_dirs = list(spec.package_dirs)
        try:  # the collision meshes' paths are absolute in the spec's text
            geom = pin.buildGeomFromUrdfString(full, spec.urdf_text, pin.GeometryType.COLLISION,
                                               package_dirs=[str(d) for d in self.package_dirs])
        except (RuntimeError, ValueError, OSError) as exc:
            text = " ".join(str(exc).split())
            text = text.split(" message: ", 1)[-1].removesuffix(" Hint: the mesh directory may be wrong.")
            raise RobotModelError(f"cannot load the collision geometry of {self.urdf_path.name}: {text}") from None
        if lock_ids:
            model, geom = pin.buildReducedModel(full, geom, lock_ids, pin.neutral(full))
        else:
            model = full
        if model.nv == 0:
            locked = f" once {choices_text(spec.locked_joints)} are locked" if spec.locked_joints else ""
            raise RobotModelError(f"URDF {self.urdf_path.name} has no movable joint{locked}: an arm needs "
                                  "revolute, continuous or prismatic joints")
        self._check_joint_types(model)
        self._check_link_inertias(root)
        self._check_moving_bodies(model)
        self.n = model.nv
        self.joint_names = tuple(model.names[1:])
        self._build_configuration_map(model)
        self._set_limits(model, spec)
        armature = (self.tau_max / DEFAULT_ARMATURE_ACCELERATION if spec.armature is None
                    else spec.armature)
        self.armature = _checks.frozen_array(_checks.vector("robot.armature", armature, self.n, minimum=0.0, allow_scalar=True))
        model.armature[:] = self.armature
        self.friction = spec.friction if spec.friction is not None else FrictionParameters.zero(self.n)
        if self.friction.n != self.n:
            raise ConfigError("robot.friction.viscous", list(self.friction.viscous),
                              f"must have {self.n} entries (one per joint)")
        self.home = _checks.frozen_array(np.zeros(self.n) if spec.home is None else
                                         _checks.vector("robot.home", spec.home, self.n))
        # (a robot given no home may have its zero pose outside its limits)
        home_inside = bool(np.all((self.home >= self.q_min) & (self.home <= self.q_max)))
        if spec.home is not None:
            self.check_within_limits("robot.home", self.home)
        self.link_names = tuple(f.name for f in model.frames if f.type == pin.FrameType.BODY)
        self.tcp_frame = spec.tcp
        self.tcp_frame_id = self._find_link_frame(model, spec.tcp, "TCP frame")
        self.capsules = self._build_capsules(model, geom, spec)
        self.capsule_frame_ids = self._add_capsule_frames(model)
        self.pin_model = model
        self.geometry_model = geom
        self._data = model.createData()
        if home_inside:  # (a real robot given no home starts where it is measured)
            g, J = np.abs(self.gravity(self.home)), self.tcp_jacobian(self.home)
            self._check_holds_itself(g)
            self._check_resists_a_push(g, J)
            if spec.home is not None:
                self._check_home_conditioned(J)
        self._convex = _SharedCache()
        self._base = _SharedCache()

    @property
    def convex_bodies(self) -> tuple[ConvexBody, ...]:
        """The moving links' convex collision geometry (hulls of the URDF collision meshes,
        primitives as they are), built on first use: see :mod:`leadthrough.robot.convex`."""
        if self._convex.value is None:
            self._convex.value = convex_bodies(self.pin_model, self.geometry_model, self._owner_link)
        return self._convex.value

    @property
    def base_bodies(self) -> tuple[ConvexBody, ...]:
        """The fixed base's convex collision geometry, placed in the world frame (no joint moves
        it, so no controller keeps it from an obstacle), built on first use."""
        if self._base.value is None:
            self._base.value = base_bodies(self.pin_model, self.geometry_model, self._owner_link)
        return self._base.value

    # -- construction -------------------------------------------------------------------------
    def _check_joint_types(self, model) -> None:
        for jid in range(1, model.njoints):
            short = model.joints[jid].shortname()
            if short not in _REVOLUTE + _CONTINUOUS + _PRISMATIC:
                raise RobotModelError(
                    f"joint {model.names[jid]!r} is of type {short}; supported are revolute, "
                    "continuous and prismatic joints (lock the others with locked_joints)")

    def check_within_limits(self, field: str, q: np.ndarray) -> None:
        """Raise a ConfigError naming ``field`` if a joint of the pose q [rad] is outside its
        position limits."""
        outside = np.flatnonzero((q < self.q_min) | (q > self.q_max))
        if outside.size:
            j = outside[0]
            raise ConfigError(field, np.asarray(q).tolist(), f"joint {self.joint_names[j]} = {q[j]:g} rad "
                              f"is outside [{self.q_min[j]:g}, {self.q_max[j]:g}]")

    def _check_holds_itself(self, g: np.ndarray) -> None:
        """Every joint holds the arm against gravity at the home pose within HOLDING_SHARE of
        its effort limit: an arm that needs (nearly) all of it only to stand (a URDF that leaves
        out a gravity spring, e.g. Baxter's shoulder: 92 %) gives way to any push and falls.
        Not checked for a robot given no home whose zero pose lies outside its limits (a real
        robot's session starts where it is measured). g: |G(home)| [N m]."""
        share = g / self.tau_max
        j = int(np.argmax(share))
        if share[j] > HOLDING_SHARE:
            raise RobotModelError(
                f"joint {self.joint_names[j]!r} needs {g[j]:.3g} N m of its {self.tau_max[j]:.3g} N m effort limit "
                f"to hold the arm against gravity at the home pose ({share[j]:.0%}; at most {HOLDING_SHARE:.0%}, "
                "the rest is for the operator's push and for braking); give effort_limits in a robot file "
                "(a joint with a gravity spring holds more than its motor alone) or another home")

    def _check_home_conditioned(self, J: np.ndarray) -> None:
        """The robot file's home keeps the TCP Jacobian's smallest singular value >=
        HOME_SINGULAR_MIN (Centauro's arm at a first home: 0.016; the observer damped its
        wrench estimate, and not one of Exp. 1's six pushes took an axis)."""
        s_min = float(np.linalg.svd(J, compute_uv=False)[-1])
        if s_min < HOME_SINGULAR_MIN:
            raise ConfigError("robot.home", self.home.tolist(),
                              f"the TCP Jacobian's smallest singular value there is {s_min:.3g} (at least "
                              f"{HOME_SINGULAR_MIN:g}): near a singularity the observer damps its wrench "
                              "estimate and no axis is taken; choose a home away from singularities")

    def _check_resists_a_push(self, g: np.ndarray, J: np.ndarray) -> None:
        """Every joint holds gravity plus a normal push at the tool (NORMAL_PUSH_FORCE or
        NORMAL_PUSH_TORQUE, in its worst direction: |J_v,j| F or |J_w,j| M) at the home pose
        within its effort limit. The controller keeps the tool on one axis by resisting the
        push's other components; a joint the push alone overpowers cannot (Romeo's wrist,
        0.6 N m: a 1.6 N m turn needs 2 N m of it, and the tool left its axis by 12 mm and
        24 deg). g: |G(home)| [N m], J: the TCP Jacobian at home."""
        push = np.maximum(NORMAL_PUSH_FORCE * np.linalg.norm(J[:3], axis=0),
                          NORMAL_PUSH_TORQUE * np.linalg.norm(J[3:], axis=0))
        need = g + push
        j = int(np.argmax(need / self.tau_max))
        if need[j] > self.tau_max[j]:
            raise RobotModelError(
                f"joint {self.joint_names[j]!r} cannot resist a normal push at the tool: gravity and "
                f"{NORMAL_PUSH_FORCE:g} N or {NORMAL_PUSH_TORQUE:g} N m need up to {need[j]:.3g} N m of its "
                f"{self.tau_max[j]:.3g} N m effort limit at the home pose; give effort_limits in a robot file "
                "(if the URDF understates them), another home, or a TCP closer to the wrist")

    def _check_link_inertias(self, root) -> None:
        """Every <inertial> of a link that moves is physical: mass >= 0, a symmetric inertia
        tensor with positive principal moments that satisfy the triangle inequality (A + B >=
        C). A link welded to the base (by fixed or locked joints only) never moves and its
        inertia enters no dynamics: a mobile robot's antenna is not a reason to refuse its arm."""
        static = static_links(self._joint_tree, self.spec.locked_joints)
        for link in root.iter("link"):
            inertial = link.find("inertial")
            if inertial is None or link.get("name") in static:
                continue
            name = link.get("name")
            mass_el, inertia_el = inertial.find("mass"), inertial.find("inertia")
            try:
                mass = float(mass_el.get("value")) if mass_el is not None else 0.0
                tensor = (np.zeros((3, 3)) if inertia_el is None else _inertia_tensor(inertia_el))
            except (TypeError, ValueError):
                raise RobotModelError(f"link {name!r} of {self.urdf_path.name}: its <inertial> holds a value "
                                      "that is not a number") from None
            if not np.isfinite(mass) or mass < 0.0 or not np.all(np.isfinite(tensor)):
                raise RobotModelError(f"link {name!r} of {self.urdf_path.name} has mass {mass:g} kg: a mass "
                                      "must be finite and >= 0")
            if not tensor.any():
                continue  # a point mass (or nothing): checked with the body it belongs to
            if not inertia_moments_physical(tensor):
                moments = np.linalg.eigvalsh(tensor)
                raise RobotModelError(
                    f"link {name!r} of {self.urdf_path.name} has an inertia tensor with principal moments "
                    f"{', '.join(f'{v:.4g}' for v in moments)} kg m^2: they must be >= 0 and satisfy "
                    "A + B >= C (a physical rigid body)")

    def _check_moving_bodies(self, model) -> None:
        """Every body a joint moves (its link and whatever is welded to it) has a mass and a
        rotational inertia: without them the dynamics (and the simulator) are undefined."""
        child_of = {jname: child for jname, (_, _, child) in self._joint_tree.items()}
        for jid in range(1, model.njoints):
            inertia = model.inertias[jid]
            moments = np.linalg.eigvalsh(np.asarray(inertia.inertia))
            if inertia.mass > 1e-9 and moments[0] > 1e-12:
                continue
            joint = model.names[jid]
            link = child_of.get(joint, joint)
            what = ("has no <inertial>" if self._link_without_inertial(link) else
                    f"has mass {inertia.mass:g} kg and principal inertias "
                    f"{', '.join(f'{v:.3g}' for v in moments)} kg m^2")
            raise RobotModelError(f"link {link!r} of {self.urdf_path.name} is moved by joint {joint!r} but "
                                  f"{what} (nor does anything welded to it): a moving link needs a mass "
                                  "> 0 and a positive inertia; give it an <inertial>, or lock the joint")

    def _link_without_inertial(self, link: str) -> bool:
        root = ET.fromstring(self.spec.urdf_text)
        for el in root.iter("link"):
            if el.get("name") == link:
                return el.find("inertial") is None
        return False

    def _build_configuration_map(self, model) -> None:
        plain_q, plain_v, cont_q, cont_v = [], [], [], []
        self.continuous = np.zeros(model.nv, dtype=bool)
        self.prismatic = np.zeros(model.nv, dtype=bool)
        for jid in range(1, model.njoints):
            joint = model.joints[jid]
            if joint.shortname() in _CONTINUOUS:
                cont_q.append(joint.idx_q)
                cont_v.append(joint.idx_v)
                self.continuous[joint.idx_v] = True
            else:
                plain_q.append(joint.idx_q)
                plain_v.append(joint.idx_v)
                self.prismatic[joint.idx_v] = joint.shortname() in _PRISMATIC
        self._plain_q = np.array(plain_q, dtype=int)
        self._plain_v = np.array(plain_v, dtype=int)
        self._cont_q = np.array(cont_q, dtype=int)
        self._cont_v = np.array(cont_v, dtype=int)
        self._identity_config = model.nq == model.nv and not cont_q
        self.nq_pinocchio = model.nq

    def _set_limits(self, model, spec: RobotSpec) -> None:
        n = model.nv
        q_min = np.full(n, -np.inf)
        q_max = np.full(n, np.inf)
        q_min[self._plain_v] = model.lowerPositionLimit[self._plain_q]
        q_max[self._plain_v] = model.upperPositionLimit[self._plain_q]
        bad = np.flatnonzero(~(q_min < q_max))
        if bad.size:
            raise RobotModelError(f"joint {self.joint_names[bad[0]]!r} has an empty position range "
                                  f"[{q_min[bad[0]]}, {q_max[bad[0]]}] in the URDF")
        qd_max = (np.array(model.velocityLimit, dtype=float) if spec.velocity_limits is None
                  else _checks.vector("robot.velocity_limits", spec.velocity_limits, n, positive_only=True))
        tau_max = (np.array(model.effortLimit, dtype=float) if spec.effort_limits is None
                   else _checks.vector("robot.effort_limits", spec.effort_limits, n, positive_only=True))
        for label, values, key in (("velocity", qd_max, "velocity_limits"), ("effort", tau_max, "effort_limits")):
            bad = np.flatnonzero(~(values > 0) | ~np.isfinite(values))
            if bad.size:
                raise RobotModelError(f"joint {self.joint_names[bad[0]]!r} has no {label} limit in the "
                                      f"URDF ({values[bad[0]]}); give {key} in a robot file")
        qdd = DEFAULT_ACCELERATION_LIMIT if spec.acceleration_limits is None else spec.acceleration_limits
        qdd_max = _checks.vector("robot.acceleration_limits", qdd, n, positive_only=True, allow_scalar=True)
        self.q_min = _checks.frozen_array(q_min)
        self.q_max = _checks.frozen_array(q_max)
        self.qd_max = _checks.frozen_array(qd_max)
        self.tau_max = _checks.frozen_array(tau_max)
        self.qdd_max = _checks.frozen_array(qdd_max)

    def _find_link_frame(self, model, name: str, what: str) -> int:
        links = self.link_names
        if name not in links:
            raise RobotModelError(f"{what} {name!r} is not a link of {self.urdf_path.name}; "
                                  f"links are {choices_text(links)}")
        return model.getFrameId(name, pin.FrameType.BODY)

    def _owner_link(self, link: str) -> str:
        """The link a locked child is welded to (fingers -> hand)."""
        parents = {child: (jname, parent) for jname, (_, parent, child) in self._joint_tree.items()}
        while link in parents and parents[link][0] in self.spec.locked_joints:
            link = parents[link][1]
        return link

    def _build_capsules(self, model, geom, spec: RobotSpec) -> tuple[Capsule, ...]:
        if spec.capsules is not None:
            for capsule in spec.capsules:
                self._find_link_frame(model, capsule.link, "capsule link")
            return tuple(spec.capsules)
        groups: dict[str, list[np.ndarray]] = {}
        for obj in geom.geometryObjects:
            if obj.parentJoint == 0:
                continue  # fixed to the base: it never moves, no constraint can help
            frame = model.frames[obj.parentFrame]
            link = self._owner_link(frame.name if frame.type == pin.FrameType.BODY else
                                    model.frames[frame.parentFrame].name)
            link_id = self._find_link_frame(model, link, "link")
            # geometry placement is in the parent joint frame; express it in the link frame
            link_in_joint = model.frames[link_id].placement
            in_link = (link_in_joint.inverse() * obj.placement).homogeneous
            groups.setdefault(link, []).append(geometry_spheres(obj.geometry, in_link))
        capsules = []
        for link, parts in groups.items():
            a, b, radius = fit_capsule(np.vstack(parts), extra_axes=np.eye(3))
            capsules.append(Capsule(link, a, b, radius))
        order = {name: i for i, name in enumerate(f.name for f in model.frames)}
        return tuple(sorted(capsules, key=lambda c: order[c.link]))

    def _add_capsule_frames(self, model) -> tuple[tuple[int, int], ...]:
        ids = []
        for capsule in self.capsules:
            link_id = model.getFrameId(capsule.link, pin.FrameType.BODY)
            link = model.frames[link_id]
            pair = []
            for tag, point in (("a", capsule.a), ("b", capsule.b)):
                placement = link.placement * pin.SE3(np.eye(3), np.asarray(point, dtype=float))
                frame = pin.Frame(f"{capsule.link}__capsule_{tag}", link.parentJoint, link_id,
                                  placement, pin.FrameType.OP_FRAME)
                pair.append(model.addFrame(frame, False))
            ids.append(tuple(pair))
        return tuple(ids)

    # -- coordinates ----------------------------------------------------------------------------
    def configuration(self, q: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Pinocchio's configuration vector for joint coordinates ``q`` [rad or m]."""
        if self._identity_config:
            return q
        if out is None:
            out = np.empty(self.nq_pinocchio)
        out[self._plain_q] = q[self._plain_v]
        angles = q[self._cont_v]
        out[self._cont_q] = np.cos(angles)
        out[self._cont_q + 1] = np.sin(angles)
        return out

    def coordinates(self, config: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`configuration`."""
        if self._identity_config:
            return np.array(config, dtype=float)
        q = np.empty(self.n)
        q[self._plain_v] = config[self._plain_q]
        q[self._cont_v] = np.arctan2(config[self._cont_q + 1], config[self._cont_q])
        return q

    def new_data(self) -> pin.Data:
        """A fresh Pinocchio workspace, for blocks that keep their own (hot path)."""
        return self.pin_model.createData()

    # -- dynamics (eq. 1) -----------------------------------------------------------------------
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """B(q) [kg m^2], armature included, full symmetric (n, n)."""
        # the Python binding returns the full symmetric matrix (it symmetrises crba's result)
        return pin.crba(self.pin_model, self._data, self.configuration(q)).copy()

    def coriolis_matrix(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """C(q, qd) [kg m^2/s] with Bdot - 2C skew-symmetric (Pinocchio's factorisation)."""
        return pin.computeCoriolisMatrix(self.pin_model, self._data, self.configuration(q), qd).copy()

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """G(q) [N m]."""
        return pin.computeGeneralizedGravity(self.pin_model, self._data, self.configuration(q)).copy()

    def potential_energy(self, q: np.ndarray) -> float:
        """Gravitational potential energy [J]; G is its gradient."""
        return float(pin.computePotentialEnergy(self.pin_model, self._data, self.configuration(q)))

    def friction_torque(self, qd: np.ndarray, friction: FrictionParameters | None = None) -> np.ndarray:
        """F(qd) [N m] with the model's (or the given) friction parameters."""
        return (friction or self.friction).torque(np.asarray(qd, dtype=float))

    def inverse_dynamics(self, q, qd, qdd, friction: FrictionParameters | bool = True) -> np.ndarray:
        """tau = B qdd + C qd + G + F [N m] (eq. 1 with tau_ext = 0).

        ``friction``: True for the model's friction, False for none, or explicit parameters.
        """
        tau = pin.rnea(self.pin_model, self._data, self.configuration(q), qd, qdd).copy()
        if friction is True:
            tau += self.friction.torque(qd)
        elif isinstance(friction, FrictionParameters):
            tau += friction.torque(qd)
        return tau

    # -- kinematics -------------------------------------------------------------------------
    def tcp_pose(self, q: np.ndarray) -> Pose:
        pin.framesForwardKinematics(self.pin_model, self._data, self.configuration(q))
        placement = self._data.oMf[self.tcp_frame_id]
        return Pose(placement.translation.copy(), placement.rotation.copy())

    def tcp_jacobian(self, q: np.ndarray) -> np.ndarray:
        """J(q) (6, n): TCP linear [m/s] and angular [rad/s] velocity per joint velocity."""
        J = pin.computeFrameJacobian(self.pin_model, self._data, self.configuration(q),
                                     self.tcp_frame_id, LWA)
        return np.array(J, dtype=float).reshape(6, self.n)  # a 1-joint model comes back as (6,)

    def tcp_jdot_qd(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Jdot(q, qd) qd (6,): the TCP's classical acceleration [m/s^2, rad/s^2] at qdd = 0."""
        pin.forwardKinematics(self.pin_model, self._data, self.configuration(q), qd, np.zeros(self.n))
        return pin.getFrameClassicalAcceleration(self.pin_model, self._data, self.tcp_frame_id,
                                                 LWA).vector.copy()

    def tcp_twist(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """J(q) qd (6,): TCP linear [m/s] and angular [rad/s] velocity, base axes."""
        return self.tcp_jacobian(q) @ qd

    def capsule_segments(self, q: np.ndarray) -> np.ndarray:
        """World end points of every capsule's segment: (k, 2, 3) [m]."""
        pin.framesForwardKinematics(self.pin_model, self._data, self.configuration(q))
        out = np.empty((len(self.capsules), 2, 3))
        for i, (fa, fb) in enumerate(self.capsule_frame_ids):
            out[i, 0] = self._data.oMf[fa].translation
            out[i, 1] = self._data.oMf[fb].translation
        return out

    def capsule_endpoint_jacobians(self, q: np.ndarray) -> np.ndarray:
        """Linear Jacobians of every capsule's end points: (k, 2, 3, n) [m/rad]."""
        model, data = self.pin_model, self._data
        pin.computeJointJacobians(model, data, self.configuration(q))
        pin.updateFramePlacements(model, data)
        out = np.empty((len(self.capsules), 2, 3, self.n))
        for i, (fa, fb) in enumerate(self.capsule_frame_ids):
            out[i, 0] = pin.getFrameJacobian(model, data, fa, LWA)[:3]
            out[i, 1] = pin.getFrameJacobian(model, data, fb, LWA)[:3]
        return out

    def capsule_point_jacobian(self, q: np.ndarray, index: int, s: float) -> np.ndarray:
        """Linear Jacobian (3, n) of the point a + s (b - a) of capsule ``index``, s in [0, 1].

        Exact: on a rigid link the velocity is affine along the segment (design.md, eq. 20).
        """
        jac = self.capsule_endpoint_jacobians(q)[index]
        return (1.0 - s) * jac[0] + s * jac[1]

    def __repr__(self) -> str:
        return (f"RobotModel({self.name!r}, n={self.n}, tcp={self.tcp_frame!r}, "
                f"capsules={len(self.capsules)})")
