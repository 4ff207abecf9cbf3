"""The pendant's 3-D scene, shared by every page: the robot, the obstacles, the TCP and arrows.

* the robot from its URDF meshes (visual meshes, or the far lighter collision meshes for
  software rendering), moved to the joints of every snapshot;
* the obstacles, and on request their clearance shells: the set of points within the
  clearance of each obstacle (the convex hull of the obstacle's vertices each grown by a
  sphere of that radius, which is exactly that set for a convex obstacle, tessellated);
* the TCP frame; the selected axis as an arrow at the TCP (blue: a translation, along the
  push; purple: a rotation, about it by the right-hand rule);
* the controller's estimated force (magenta, :data:`FORCE_SCALE`) and moment (orange,
  :data:`MOMENT_SCALE`) at the TCP; in simulation also the handle's spring force (grey);
* the stored waypoints (small frames with their names) and the path of a replay.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import trimesh
import viser

from ..io.robot_files import resolve_mesh_path
from ..robot.model import RobotModel

FORCE_SCALE = 0.005  # [m/N] arrow length per newton (40 N: 0.2 m)
MOMENT_SCALE = 0.05  # [m/(N m)] arrow length per newton metre (4 N m: 0.2 m)
AXIS_LENGTH = 0.15  # [m] the selected axis' arrow
SHOWN_FORCE = 1.0  # [N] smaller estimates are not drawn (the estimate's noise at rest is ~0.5 N)
SHOWN_MOMENT = 0.1  # [N m]
# A drawn arrow is hidden again only below this share of its threshold: an estimate hovering
# at the threshold (the moment's noise at rest) would otherwise toggle it every few frames,
# and every toggle is a scene message and a redraw in the browser.
HIDE_SHARE = 0.7
ROBOT_COLOR = (237, 140, 46)  # collision meshes (software rendering): one colour
OBSTACLE_COLOR = (90, 110, 200)
SHELL_COLOR = (250, 200, 60)
CAMERA_POSITION = (1.35, -1.25, 0.95)  # [m] the initial view, from the front right
CAMERA_LOOK_AT = (0.3, 0.0, 0.4)


def mesh_handler(model: RobotModel):
    """yourdfpy's filename handler resolving meshes as the model does (package://, relative)."""
    def handler(fname: str) -> str:
        return str(resolve_mesh_path(fname, model.urdf_path, list(model.package_dirs)))
    return handler


class RobotView:
    """The robot's meshes (loaded from its URDF by yourdfpy), one frame per link, posed by the
    model's forward kinematics (Pinocchio) at the joint values [rad] of each snapshot."""

    def __init__(self, server: viser.ViserServer, model: RobotModel, meshes: str = "visual"):
        import yourdfpy

        visual = meshes == "visual"
        urdf = yourdfpy.URDF.load(str(model.urdf_path), build_scene_graph=visual, load_meshes=visual,
                                  build_collision_scene_graph=not visual, load_collision_meshes=not visual,
                                  filename_handler=mesh_handler(model))
        graph = urdf.scene if visual else urdf.collision_scene
        self.model = model
        self._data = model.pin_model.createData()
        self.root = server.scene.add_frame("/robot", show_axes=False)
        self._links: dict[str, tuple[int, object]] = {}
        for name, mesh in graph.geometry.items():
            link = graph.graph.transforms.parents[name]
            if link not in self._links:
                frame = model.pin_model.getFrameId(link)
                if frame >= model.pin_model.nframes:
                    continue  # a link the model does not have
                self._links[link] = (frame, server.scene.add_frame(f"/robot/{link}", show_axes=False))
            mesh = mesh.copy()
            mesh.apply_transform(urdf.get_transform(name, link, collision_geometry=not visual))
            node = f"/robot/{link}/{name.replace('/', '_')}"
            if visual:
                server.scene.add_mesh_trimesh(node, mesh)
            else:
                server.scene.add_mesh_simple(node, mesh.vertices, mesh.faces, color=ROBOT_COLOR)
        self._last = None
        self.update(np.array(model.home))

    def update(self, q: np.ndarray) -> None:
        if self._last is not None and np.max(np.abs(q - self._last)) < 1e-5:
            return
        self._last = np.array(q, dtype=float)
        model, data = self.model.pin_model, self._data
        pin.framesForwardKinematics(model, data, self.model.configuration(self._last))
        for frame, handle in self._links.values():
            placement = data.oMf[frame]
            quaternion = pin.Quaternion(placement.rotation)
            handle.position = placement.translation
            handle.wxyz = (quaternion.w, quaternion.x, quaternion.y, quaternion.z)

    @property
    def visible(self) -> bool:
        return self.root.visible

    @visible.setter
    def visible(self, value: bool) -> None:
        self.root.visible = value


def hull_mesh(points: np.ndarray) -> trimesh.Trimesh:
    return trimesh.convex.convex_hull(np.asarray(points, dtype=float))


def shell_points(vertices: np.ndarray, radius: float) -> np.ndarray:
    """The vertices each grown by a sphere of ``radius`` [m] (hull = the clearance shell)."""
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=radius).vertices
    return (np.asarray(vertices)[:, None, :] + sphere[None, :, :]).reshape(-1, 3)


def wxyz_of(rotation: np.ndarray) -> np.ndarray:
    return viser.transforms.SO3.from_matrix(np.asarray(rotation, dtype=float)).wxyz


def arrow(start: np.ndarray, vector: np.ndarray) -> np.ndarray:
    return np.array([[start, start + vector]], dtype=np.float32)


class PendantScene:
    """Builds the shared scene on ``server`` and updates it from snapshots.

    Args:
        model: the robot. obstacles: typed obstacles. clearance [m]: the shells' radius.
        meshes: "visual" (the URDF's visual meshes) or "collision" (light, for software WebGL).
        lite: no environment map and no shadows (software WebGL renders them very slowly).
    """

    def __init__(self, server: viser.ViserServer, model: RobotModel, obstacles=(), clearance: float = 0.0, *,
                 meshes: str = "visual", lite: bool = False):
        self.server = server
        scene = server.scene
        server.initial_camera.position = CAMERA_POSITION
        server.initial_camera.look_at = CAMERA_LOOK_AT
        if lite:
            scene.configure_environment_map(None)
            scene.configure_default_lights(cast_shadow=False)
            scene.add_light_hemisphere("/lights/fill", sky_color=(255, 255, 255), ground_color=(120, 120, 120),
                                       intensity=2.5)
        scene.add_grid("/ground", width=2.0, height=2.0, cell_size=0.1, section_size=0.5, position=(0.3, 0.0, 0.0))
        self.robot = RobotView(server, model, meshes)
        self.shells = []
        for i, obstacle in enumerate(obstacles):
            vertices = np.asarray(obstacle.vertices)
            if obstacle.kind == "point":
                scene.add_icosphere(f"/obstacles/{i}", radius=0.01, color=OBSTACLE_COLOR, position=vertices[0])
            else:
                body = hull_mesh(vertices)
                scene.add_mesh_simple(f"/obstacles/{i}", body.vertices, body.faces, color=OBSTACLE_COLOR)
            if clearance > 0.0:
                shell = hull_mesh(shell_points(vertices, clearance))
                self.shells.append(scene.add_mesh_simple(f"/obstacles/{i}_shell", shell.vertices, shell.faces,
                                                         color=SHELL_COLOR, opacity=0.3, visible=False))
        self.tcp = scene.add_frame("/tcp", axes_length=0.08, axes_radius=0.004)
        zero = np.zeros((1, 2, 3), dtype=np.float32)
        self.axis = scene.add_arrows("/axis", zero, colors=(30, 120, 255), shaft_radius=0.006, head_radius=0.016,
                                     head_length=0.035, visible=False)
        self.force = scene.add_arrows("/force", zero, colors=(220, 40, 200), shaft_radius=0.004, head_radius=0.012,
                                      head_length=0.03, visible=False)
        self.moment = scene.add_arrows("/moment", zero, colors=(255, 140, 0), shaft_radius=0.004,
                                       head_radius=0.012, head_length=0.03, visible=False)
        self.spring = scene.add_arrows("/spring", zero, colors=(120, 120, 120), shaft_radius=0.002,
                                       head_radius=0.007, head_length=0.02, visible=False)
        self._waypoints: list = []
        self._path = None

    # -- per snapshot ---------------------------------------------------------------------------
    def update(self, snap) -> None:
        self.robot.update(snap.q)
        p = np.array(snap.tcp_position)
        rotation = snap.tcp_rotation.reshape(3, 3)
        self.tcp.position = p
        self.tcp.wxyz = wxyz_of(rotation)
        state, axis = int(snap.state), int(snap.axis)
        if 2 <= state <= 7 and axis >= 0:
            direction = np.zeros(3)
            direction[axis] = 1.0
            rotational = state >= 5
            part = snap.wrench[3:] if rotational else snap.wrench[:3]
            if part[axis] < 0.0:
                direction = -direction
            self.axis.points = arrow(p, AXIS_LENGTH * direction)
            self.axis.colors = np.array([(150, 60, 220) if rotational else (30, 120, 255)], dtype=np.uint8)
            self.axis.visible = True
        else:
            self.axis.visible = False
        self._vector(self.force, p, snap.wrench[:3], FORCE_SCALE, SHOWN_FORCE)
        self._vector(self.moment, p, snap.wrench[3:], MOMENT_SCALE, SHOWN_MOMENT)
        self._vector(self.spring, p, snap.push[:3], FORCE_SCALE, SHOWN_FORCE)

    @staticmethod
    def _vector(handle, start, value, scale, shown) -> None:
        """Draw ``value`` (scaled to metres by ``scale``) from ``start`` when its size reaches
        ``shown``; a drawn one stays until it falls below HIDE_SHARE of that (hysteresis)."""
        size = float(np.linalg.norm(value))
        visible = bool(handle.visible)
        if not math.isfinite(size) or size < (HIDE_SHARE * shown if visible else shown):
            if visible:
                handle.visible = False
            return
        handle.points = arrow(start, scale * np.asarray(value))
        if not visible:
            handle.visible = True

    # -- on request -----------------------------------------------------------------------------
    def show_shells(self, visible: bool) -> None:
        for shell in self.shells:
            shell.visible = visible

    def set_waypoints(self, waypoints) -> None:
        """Small frames and names at the stored poses (a frame's name goes with it)."""
        for handle in self._waypoints:
            handle.remove()
        self._waypoints = []
        scene = self.server.scene
        for i, w in enumerate(waypoints):
            self._waypoints.append(scene.add_frame(f"/waypoints/{i}", axes_length=0.04, axes_radius=0.002,
                                                   position=w.position, wxyz=w.quaternion))
            scene.add_label(f"/waypoints/{i}/name", f"#{i + 1} {w.name}", position=(0.0, 0.0, -0.03))

    def set_path(self, points) -> None:
        """The TCP path of a planned replay (None: remove it)."""
        if self._path is not None:
            self._path.remove()
            self._path = None
        if points is not None and len(points) >= 2:
            pts = np.asarray(points, dtype=np.float32)
            segments = np.stack([pts[:-1], pts[1:]], axis=1)
            self._path = self.server.scene.add_line_segments("/replay_path", segments, colors=(20, 160, 80),
                                                             thickness=3.0, thickness_units="screen")
