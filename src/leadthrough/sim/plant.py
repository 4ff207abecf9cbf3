"""The simulated robot: a MuJoCo plant with its own truth and an industrial joint servo.

design.md Sec. 4. The plant is loaded from the same URDF as the controller's RobotModel, but
its physics differ the way a real robot differs from its model: seeded relative errors on
link masses and inertias, joint viscous damping and static friction (MuJoCo ``damping`` and
``frictionloss``), armature, torque-sensor noise and optional encoder noise. A joint servo
(PD + model feed-forward, as in an industrial axis controller) runs at the plant rate and
follows the references; the *measured* motor torque is what the servo commands, plus noise.
The operator's push is a wrench at the TCP (``mj_applyFT``). Obstacles are MuJoCo geoms, so
contacts are counted by the physics, not by the controller's own capsules.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from .. import _checks
from ..errors import ConfigError, RobotModelError
from ..robot.model import RobotModel
from .mujoco_model import POINT_OBSTACLE_RADIUS, build_mujoco, obstacle_kind
from .servo import JointServo

SIMULATION_VERSION = 5  # bump when the simulated physics or servo change (keys identification caches)
SERVO_RATE_SHARE = 0.1  # the velocity loops' bandwidth may be at most this share of the plant rate
SERVO_BANDWIDTH_HZ = 60.0  # [Hz] the default velocity-loop bandwidth (lower if the plant rate needs it)


@dataclass(frozen=True)
class PlantConfig:
    """Truth of the simulated robot and its servo.

    Attributes:
        rate_hz: [Hz] physics and servo rate.
        inertia_error: relative amplitude of the seeded uniform perturbation of every link's
            mass and principal inertias (0.05 = up to +-5 %).
        viscous: [N m s/rad] true joint viscous damping (scalar or per joint).
        static: [N m] true static friction (MuJoCo frictionloss), scalar or per joint.
        armature: [kg m^2] true reflected motor inertia; None = the model's.
        torque_noise: [N m] std of the measured motor torque noise.
        encoder_noise: [rad] std of the measured joint position noise.
        velocity_noise: [rad/s] std of the measured joint velocity noise.
        servo_bandwidth_hz: [Hz] bandwidth of each joint's velocity loop (see :class:`JointServo`);
            None: the default for ``rate_hz`` (:attr:`servo_bandwidth`).
        seed: seed of the perturbations and noise.
    """

    rate_hz: float = 1000.0
    inertia_error: float = 0.0
    viscous: np.ndarray | float = 0.0
    static: np.ndarray | float = 0.0
    armature: np.ndarray | float | None = None
    torque_noise: float = 0.0
    encoder_noise: float = 0.0
    velocity_noise: float = 0.0
    servo_bandwidth_hz: float | None = None
    seed: int = 0

    def __post_init__(self):
        _checks.in_range("plant.rate_hz", self.rate_hz, 50.0, 20000.0)
        _checks.in_range("plant.inertia_error", self.inertia_error, 0.0, 0.5)
        _checks.non_negative("plant.torque_noise", self.torque_noise)
        _checks.non_negative("plant.encoder_noise", self.encoder_noise)
        _checks.non_negative("plant.velocity_noise", self.velocity_noise)
        _checks.integer("plant.seed", self.seed, 0)
        limit = SERVO_RATE_SHARE * self.rate_hz
        if self.servo_bandwidth_hz is None:
            return
        _checks.positive("plant.servo_bandwidth_hz", self.servo_bandwidth_hz)
        if self.servo_bandwidth_hz > limit:
            raise ConfigError("plant.servo_bandwidth_hz", self.servo_bandwidth_hz,
                              f"must be <= rate_hz / {1 / SERVO_RATE_SHARE:g} = {limit:g} for a stable "
                              "discrete servo")

    @property
    def dt(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def servo_bandwidth(self) -> float:
        """[Hz] the servo's bandwidth in use: ``servo_bandwidth_hz``, or when that is None
        :data:`SERVO_BANDWIDTH_HZ`, or ``rate_hz`` / 10 if that is lower. Resolved on every read,
        so ``dataclasses.replace(config, rate_hz=...)`` gets the new rate's default."""
        if self.servo_bandwidth_hz is not None:
            return self.servo_bandwidth_hz
        return min(SERVO_BANDWIDTH_HZ, SERVO_RATE_SHARE * self.rate_hz)


@dataclass
class PlantSample:
    """What one plant step returns. ``q``, ``qd``, ``tau`` are the *measured* signals
    (with noise); the rest is ground truth the controller never sees. The arrays are
    reused (some are views of the simulator's state): copy what you keep."""

    t: float = 0.0
    q: np.ndarray = field(default_factory=lambda: np.zeros(0))
    qd: np.ndarray = field(default_factory=lambda: np.zeros(0))
    tau: np.ndarray = field(default_factory=lambda: np.zeros(0))
    q_true: np.ndarray = field(default_factory=lambda: np.zeros(0))
    qd_true: np.ndarray = field(default_factory=lambda: np.zeros(0))
    tau_ext_true: np.ndarray = field(default_factory=lambda: np.zeros(0))
    wrench: np.ndarray = field(default_factory=lambda: np.zeros(6))
    contacts: int = 0


class Plant:
    """MuJoCo simulation of ``model``'s robot with the truth of ``config``.

    Usage::

        plant = Plant(model, PlantConfig(), obstacles)
        plant.reset(model.home)
        plant.set_reference(q_ref, qd_ref)       # held (first-order) until the next call
        plant.set_wrench(force, torque)          # [N], [N m] base frame, at the TCP
        sample = plant.step()                    # one physics + servo step of 1/rate_hz
    """

    def __init__(self, model: RobotModel, config: PlantConfig | None = None, obstacles=()):
        self.model = model
        self.config = config = config or PlantConfig()
        self.n = n = model.n
        self.dt = config.dt
        self.obstacles = tuple(obstacles)
        self._rng = np.random.default_rng(config.seed)
        self.mj_model, self.mj_data, self._obstacle_names = build_mujoco(model, self.dt, self.obstacles)
        if not self.obstacles:
            # robot geoms collide with obstacles only (build_mujoco): with none, no pair can touch,
            # and MuJoCo's collision pass, which would find nothing, is skipped
            self.mj_model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
        self._set_truth()
        self._index_model()

        self.servo = JointServo(model, config.servo_bandwidth, self.dt)
        self._tau_cmd = np.zeros(n)

        self._wrench = np.zeros(6)
        self._force = self._wrench[:3]   # views: mj_applyFT reads them every step
        self._torque = self._wrench[3:]
        self._pushing = False
        self._joint_torque = np.zeros(n)
        self._disturbed = False
        self._noisy = config.encoder_noise > 0 or config.velocity_noise > 0 or config.torque_noise > 0
        self._noise = np.zeros((0, 3, n))
        self._noise_index = 0
        self._skip_measurement = False
        self._fromto = np.zeros(6)
        # noise-free signals are read-only views of the simulator's state (no copies per step;
        # a caller cannot move the robot by writing into a sample)
        noisy = self._noisy
        ro = _checks.readonly_view
        self._sample = PlantSample(
            q=np.zeros(n) if noisy else ro(self._qpos_view), qd=np.zeros(n) if noisy else ro(self._qvel_view),
            tau=np.zeros(n) if noisy else ro(self._tau_cmd), q_true=ro(self._qpos_view),
            qd_true=ro(self._qvel_view), tau_ext_true=np.zeros(n), wrench=ro(self._wrench))
        self.reset(model.home)

    def _set_truth(self) -> None:
        n, cfg, m = self.n, self.config, self.mj_model
        self.true_viscous = _checks.vector("plant.viscous", cfg.viscous, n, minimum=0.0, allow_scalar=True)
        self.true_static = _checks.vector("plant.static", cfg.static, n, minimum=0.0, allow_scalar=True)
        self.true_armature = np.array(self.model.armature if cfg.armature is None else
                                      _checks.vector("plant.armature", cfg.armature, n, minimum=0.0, allow_scalar=True))
        dofs = [m.jnt_dofadr[m.joint(name).id] for name in self.model.joint_names]
        m.dof_armature[dofs] = self.true_armature
        m.dof_damping[dofs] = self.true_viscous
        m.dof_frictionloss[dofs] = self.true_static
        self._perturb_inertia(cfg.inertia_error)

    def _index_model(self) -> None:
        m, d, names = self.mj_model, self.mj_data, self.model.joint_names
        self.tcp_body = m.body(self.model.tcp_frame).id
        self._qpos_view = _view(d.qpos, [m.jnt_qposadr[m.joint(j).id] for j in names])
        self._qvel_view = _view(d.qvel, [m.jnt_dofadr[m.joint(j).id] for j in names])
        self._applied_view = _view(d.qfrc_applied, [m.jnt_dofadr[m.joint(j).id] for j in names])
        self._ctrl_view = _view(d.ctrl, [m.actuator(f"servo_{j}").id for j in names])
        self._qacc_view = _view(d.qacc, [m.jnt_dofadr[m.joint(j).id] for j in names])
        # the simulator's arrays, looked up once (they are views of mjData's fixed buffer)
        self._qfrc_applied = d.qfrc_applied
        self._tcp_xpos = d.xpos[self.tcp_body]
        self._tcp_xmat = d.xmat[self.tcp_body].reshape(3, 3)
        self._twist = np.zeros(6)  # mj_objectVelocity's (angular, linear)
        self._twist_swapped = self._twist.reshape(2, 3)[::-1]  # a view: (linear, angular)
        self._robot_geoms = np.array([i for i in range(m.ngeom) if m.geom_contype[i] == 1])
        self._obstacle_geoms = np.array([m.geom(name).id for name in self._obstacle_names], dtype=int)
        self._obstacle_geom_set = set(int(g) for g in self._obstacle_geoms)
        self._has_obstacles = bool(self._obstacle_geoms.size)
        self._obstacle_offset = np.array([POINT_OBSTACLE_RADIUS if obstacle_kind(o) == "point" else 0.0
                                          for o in self.obstacles])

    # -- set-up ---------------------------------------------------------------------------------
    def _perturb_inertia(self, error: float) -> None:
        m = self.mj_model
        if error <= 0.0:
            return
        for body in range(1, m.nbody):
            if m.body_mass[body] <= 0.0:
                continue
            factor = 1.0 + error * self._rng.uniform(-1.0, 1.0)
            m.body_mass[body] *= factor
            m.body_inertia[body] *= 1.0 + error * self._rng.uniform(-1.0, 1.0)

    def reset(self, q0: np.ndarray, qd0: np.ndarray | None = None) -> PlantSample:
        """Place the robot at ``q0`` [rad] (at rest), hold it there, clear the push."""
        q0 = _checks.vector("q0", q0, self.n)
        if qd0 is not None:
            qd0 = _checks.vector("qd0", qd0, self.n)
        m, d = self.mj_model, self.mj_data
        mujoco.mj_resetData(m, d)
        self._qpos_view[:] = q0
        if qd0 is not None:
            self._qvel_view[:] = qd0
        mujoco.mj_forward(m, d)
        self._synced_time = d.time
        self._skip_measurement = False
        self.servo.reset()
        self.set_reference(q0, np.zeros(self.n) if qd0 is None else qd0)
        self.set_joint_torque(np.zeros(self.n))
        self.set_wrench(np.zeros(3), np.zeros(3))
        self._fill_sample()
        return self._sample

    def set_reference(self, q_ref: np.ndarray, qd_ref: np.ndarray, qdd_ref: np.ndarray | None = None) -> None:
        """Joint references [rad, rad/s, rad/s^2] from now on: the servo follows
        q_ref + qd_ref tau + qdd_ref tau^2 / 2 (tau: time since this call), which is the
        reference update (28), (29) between two controller cycles (see :class:`JointServo`)."""
        self.servo.set_reference(self.mj_data.time, q_ref, qd_ref, qdd_ref)

    def set_wrench(self, force: np.ndarray, torque: np.ndarray) -> None:
        """The operator's push [N], [N m], base-frame axes, applied at the TCP origin."""
        self._force[:] = force
        self._torque[:] = torque
        self._pushing = np.count_nonzero(self._wrench) > 0
        self._clear_applied()

    def set_joint_torque(self, tau: np.ndarray) -> None:
        """An external torque [N m] on each joint from now on (a disturbance the servo must
        hold, e.g. a payload or a hand on a link), added to the push's."""
        self._joint_torque[:] = _checks.vector("joint_torque", tau, self.n)
        self._disturbed = bool(self._joint_torque.any())
        self._clear_applied()

    def _clear_applied(self) -> None:
        if not (self._pushing or self._disturbed):
            self.mj_data.qfrc_applied[:] = 0.0
            self._sample.tau_ext_true[:] = 0.0

    # -- stepping -------------------------------------------------------------------------------
    def step(self) -> PlantSample:
        """Advance one physics step; returns the sample (reused object: copy what you keep).

        The wrench is applied with the kinematics of the step's start (MuJoCo's mj_applyFT on
        the last computed positions), i.e. at most one plant period stale. After
        :meth:`skip_measurement`, this step leaves the measured signals (``q``, ``qd``, ``tau``
        of a noisy plant) as they were, though it draws their noise as always; the truth and
        ``t`` are always updated."""
        m, d = self.mj_model, self.mj_data
        tau = self.servo.torque(d.time, self._qpos_view, self._qvel_view, self._ctrl_view)
        measure = not self._skip_measurement
        self._skip_measurement = False
        if measure or not self._noisy:  # the commanded torque, as measured (noise-free: a view of it)
            self._tau_cmd[:] = tau
        if self._pushing or self._disturbed:
            applied = self._qfrc_applied
            applied[:] = 0.0
            if self._pushing:
                mujoco.mj_applyFT(m, d, self._force, self._torque, self._tcp_xpos, self.tcp_body, applied)
            if self._disturbed:  # (adding the zero torques would change no value: mj_applyFT adds
                self._applied_view += self._joint_torque  # into the zeroed array, so holds no -0.0)
            self._sample.tau_ext_true[:] = self._applied_view
        mujoco.mj_step(m, d)
        self._fill_sample(measure)
        return self._sample

    def skip_measurement(self) -> None:
        """The next :meth:`step` need not update the measured signals: nobody reads them
        before the step after it (e.g. the plant steps of a control period but its last)."""
        self._skip_measurement = True

    def _fill_sample(self, measure: bool = True) -> None:
        # Noise-free signals are views of MuJoCo's state (no copies on the hot path).
        s = self._sample
        d = self.mj_data
        s.t = d.time
        if self._noisy:
            k = self._noise_index
            if k >= self._noise.shape[0]:
                self._refill_noise()
                k = 0
            self._noise_index = k + 1
            if measure:
                noise = self._noise[k]
                np.add(self._qpos_view, noise[0], out=s.q)
                np.add(self._qvel_view, noise[1], out=s.qd)
                np.add(self._tau_cmd, noise[2], out=s.tau)
        s.contacts = self._count_contacts() if self._has_obstacles and d.ncon else 0

    def _refill_noise(self) -> None:
        """Noise is drawn in blocks: one generator call per 1024 steps, not three per step."""
        cfg = self.config
        scale = np.array([cfg.encoder_noise, cfg.velocity_noise, cfg.torque_noise])
        block = self._rng.standard_normal((1024, 3, self.n))
        self._noise = block * scale[None, :, None]
        self._noise_index = 0

    def _count_contacts(self) -> int:
        d = self.mj_data
        count = 0
        obstacle = self._obstacle_geom_set
        for i in range(d.ncon):
            c = d.contact[i]
            if (c.geom1 in obstacle) != (c.geom2 in obstacle) and c.dist < 0.0:
                count += 1
        return count

    # -- ground truth ---------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return float(self.mj_data.time)

    def _sync_kinematics(self) -> None:
        """Positions and velocities of bodies for the *current* state (mj_step leaves them
        at the step's start); done only when ground truth is asked for."""
        d = self.mj_data
        if self._synced_time != d.time:
            mujoco.mj_kinematics(self.mj_model, d)
            mujoco.mj_comPos(self.mj_model, d)
            mujoco.mj_comVel(self.mj_model, d)
            self._synced_time = d.time

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """True TCP position [m] and rotation matrix, base frame."""
        self._sync_kinematics()
        d = self.mj_data
        return d.xpos[self.tcp_body].copy(), d.xmat[self.tcp_body].reshape(3, 3).copy()

    def tcp_position(self) -> np.ndarray:
        """True TCP position [m], base frame (a copy)."""
        self._sync_kinematics()
        return self.mj_data.xpos[self.tcp_body].copy()

    def tcp_twist(self) -> np.ndarray:
        """True TCP twist: linear [m/s] at the TCP origin, then angular [rad/s], base axes."""
        return self.tcp_twist_into(np.zeros(6))

    def tcp_twist_into(self, out: np.ndarray) -> np.ndarray:
        """:meth:`tcp_twist` written into ``out`` (6,), returned."""
        self._sync_kinematics()
        twist = self._twist
        # XBODY: at the body's frame, the TCP (BODY would be at its centre of mass, xipos, which a
        # TCP link with a mass or an inertial offset has elsewhere: z1's gripper 48 mm away)
        mujoco.mj_objectVelocity(self.mj_model, self.mj_data, mujoco.mjtObj.mjOBJ_XBODY,
                                 self.tcp_body, twist, 0)
        np.copyto(out.reshape(2, 3), self._twist_swapped)  # (linear, angular)
        return out

    def tcp_pose_into(self, position: np.ndarray, rotation: np.ndarray) -> None:
        """:meth:`tcp_pose` written into ``position`` (3,) [m] and ``rotation`` (3, 3)."""
        self._sync_kinematics()
        position[:] = self._tcp_xpos
        rotation[:] = self._tcp_xmat

    def obstacle_distances(self, distmax: float = 1.0) -> np.ndarray:
        """Smallest distance [m] from any robot geom to each obstacle (capped at distmax)."""
        self._sync_kinematics()
        m, d = self.mj_model, self.mj_data
        out = np.full(len(self._obstacle_geoms), distmax)
        for j, og in enumerate(self._obstacle_geoms):
            best = distmax
            for rg in self._robot_geoms:
                dist = mujoco.mj_geomDistance(m, d, int(rg), int(og), distmax, self._fromto)
                if dist < best:
                    best = dist
            out[j] = best + self._obstacle_offset[j]
        return out

    def min_obstacle_distance(self, distmax: float = 1.0) -> float | None:
        """Smallest robot–obstacle distance [m] (None without obstacles)."""
        if not self._obstacle_geoms.size:
            return None
        return float(self.obstacle_distances(distmax).min())

    def true_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """MuJoCo inverse dynamics (mj_inverse) at a state, the plant's truth [N m]:
        inertial, Coriolis, gravity, and passive/constraint terms (damping, frictionloss)."""
        m = self.mj_model
        d = mujoco.MjData(m)
        dofs = [m.jnt_dofadr[m.joint(j).id] for j in self.model.joint_names]
        d.qpos[[m.jnt_qposadr[m.joint(j).id] for j in self.model.joint_names]] = q
        d.qvel[dofs] = qd
        d.qacc[dofs] = qdd
        mujoco.mj_inverse(m, d)
        return d.qfrc_inverse[dofs].copy()


def _view(array: np.ndarray, index) -> np.ndarray:
    """A view of ``array`` at contiguous ``index`` (read and written every step, no copy)."""
    index = np.asarray(index, dtype=int)
    if index.size and np.all(np.diff(index) == 1):
        return array[index[0]:index[-1] + 1]
    # Locked joints become fixed and the rest keep URDF order, so the layout is contiguous;
    # anything else means the MuJoCo import reordered joints.
    raise RobotModelError(f"MuJoCo laid the robot's joints out non-contiguously ({index.tolist()})")
