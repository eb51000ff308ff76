"""Offscreen rendering of one arena with MuJoCo's renderer (EGL when there is no display).

The default camera ("track") is a free camera placed at every frame: it looks at the centre
of what matters in the game (both agents, and the game's `view_points`: the goal lines, the
ring or the ball and goal, from the game's `camera_elevation`) from the -y side, and its distance is the smallest that keeps all of it inside the
frame (`frame_points`), but not closer than a per-morphology minimum. Any camera of the
model can be named instead (the scene's fixed "side" camera: `camera="side"`).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import mujoco
import numpy as np

TRACK = "track"  # the framing free camera; other names are the model's cameras


@dataclass(frozen=True)
class Framing:
    """How the tracking camera frames a game."""

    elevation: float = -22.0  # degrees; negative looks down
    azimuth: float = 90.0  # degrees; 90 looks along +y (x to the right, agent0 starts on the left)
    margin: float = 0.9  # the framed points stay within this fraction of the half-frame
    min_distance: float = 4.5  # never closer (metres from the look-at point)


# Per agent morphology: horizontal half-size of the box framed around its centre of mass,
# and how far the box reaches above the centre of mass (the head of a standing humanoid is
# ~0.6 m above its COM; an ant's legs reach ~0.8 m out from its torso).
AGENT_BOX = {"humanoid": (0.45, 0.75), "ant": (0.9, 0.4)}
MIN_DISTANCE = {"humanoid": 4.5, "ant": 4.0}


def _framing(game) -> Framing:
    return Framing(elevation=game.camera_elevation, min_distance=MIN_DISTANCE.get(game.morphologies[0], 4.5))


def agent_points(morphology: str, com) -> np.ndarray:
    """Corners of the box framed around one agent (its COM `com`, 3 values)."""
    h, up = AGENT_BOX.get(morphology, (0.8, 0.8))
    x, y, z = (float(v) for v in com)
    top = z + up
    return np.array([(x + sx * h, y + sy * h, zz) for sx in (-1, 1) for sy in (-1, 1) for zz in (0.0, top)])


def camera_axes(azimuth: float, elevation: float):
    """(forward, right, up) unit vectors of a MuJoCo free camera."""
    az, el = np.radians(azimuth), np.radians(elevation)
    f = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    r = np.array([f[1], -f[0], 0.0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    return f, r, u


def frame_points(points, framing: Framing, fovy: float, aspect: float, centre=None, passes: int = 2):
    """Look-at point and distance of a free camera (framing's azimuth and elevation, vertical
    field of view `fovy` degrees, width / height `aspect`) that shows every point.

    Starting from the centre of the points' bounding box (or `centre` where given), the
    look-at point is moved `passes` times across the view to centre the points' image; the
    distance is the smallest that puts every point within `margin` of the half-frame, and at
    least `min_distance`.
    """
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    lookat = (p.min(0) + p.max(0)) / 2 if centre is None else np.array(centre, dtype=float)
    f, r, u = camera_axes(framing.azimuth, framing.elevation)
    tan_v = np.tan(np.radians(fovy) / 2) * framing.margin
    tan_h = tan_v * aspect

    def fit(lookat):
        q = p - lookat
        x, y, depth = q @ r, q @ u, q @ f
        # a point at camera depth z = d + q.f is inside when |x| <= z tan_h and |y| <= z tan_v
        need = np.maximum(np.abs(x) / tan_h, np.abs(y) / tan_v) - depth
        d = max(float(need.max()), framing.min_distance)
        return d, x / ((d + depth) * tan_h), y / ((d + depth) * tan_v)

    d, nx, ny = fit(lookat)
    for _ in range(passes):
        # shift by the image's off-centre, in metres at the look-at depth
        shift = r * (nx.max() + nx.min()) / 2 * d * tan_h + u * (ny.max() + ny.min()) / 2 * d * tan_v
        lookat = lookat + shift
        d, nx, ny = fit(lookat)
    return lookat, d


def project(point, lookat, distance: float, framing: Framing, fovy: float, aspect: float):
    """Normalised image coordinates (x right, y up, both in [-1, 1] when inside) of a point."""
    f, r, u = camera_axes(framing.azimuth, framing.elevation)
    q = np.asarray(point, dtype=float) - lookat
    z = distance + q @ f
    tan_v = np.tan(np.radians(fovy) / 2)
    return np.array([(q @ r) / (z * tan_v * aspect), (q @ u) / (z * tan_v)])


class ArenaRenderer:
    """Renders arena `i` of an `Arenas` as (height, width, 3) uint8 frames. Shadows,
    reflections and multisampling are off: about 7x faster in software rendering (platform
    notes). `camera`: "track" (the framing free camera) or the name of a model camera."""

    def __init__(self, arenas, width: int = 640, height: int = 480, camera: str = TRACK):
        width, height = int(width), int(height)
        if width < 1 or height < 1:
            raise ValueError(f"render size must be positive, got {width}x{height}")
        self.arenas, self.camera = arenas, camera
        self.width, self.height = width, height
        self.model = copy.copy(arenas.model)  # per-arena values are synced into this copy
        # MuJoCo's offscreen buffer (640x480 in the scene) must hold the frame
        vis = self.model.vis.global_
        vis.offwidth, vis.offheight = max(vis.offwidth, width), max(vis.offheight, height)
        self.renderer = mujoco.Renderer(self.model, height=height, width=width)
        self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        self.framing = _framing(arenas.game)
        self.free_camera = mujoco.MjvCamera()
        self.free_camera.type = mujoco.mjtCamera.mjCAMERA_FREE

    def track(self, data, i: int):
        """Place the free camera for arena i's state `data`; returns (lookat, distance)."""
        a = self.arenas
        moving, fixed = a.game.view_points(self.model, data, i)
        agents = np.concatenate(
            [agent_points(ag.morphology, data.subtree_com[ag.root_body]) for ag in a.layout.agents]
            + [np.asarray(moving, dtype=float).reshape(-1, 3)]
        )
        pts = np.concatenate([agents, np.asarray(fixed, dtype=float).reshape(-1, 3)])
        # look at the middle of everything across the view (x) and in height, but at the
        # agents' depth (y): the anchors lie behind them and perspective brings them in
        centre = (pts.min(0) + pts.max(0)) / 2
        centre[1] = (agents[:, 1].min() + agents[:, 1].max()) / 2
        fr = self.framing
        lookat, dist = frame_points(pts, fr, self.model.vis.global_.fovy, self.width / self.height, centre)
        cam = self.free_camera
        cam.lookat[:] = lookat
        cam.distance, cam.azimuth, cam.elevation = dist, fr.azimuth, fr.elevation
        return lookat, dist

    def render(self, i: int = 0):
        data = self.arenas.batch.get_data(i)
        self.arenas.game.sync_render_model(self.arenas, self.model, i)
        mujoco.mj_forward(self.model, data)  # get_data gives the state; derive poses from it
        if self.camera == TRACK:
            self.track(data, i)
            self.renderer.update_scene(data, camera=self.free_camera)
        else:
            self.renderer.update_scene(data, camera=self.camera)
        return self.renderer.render()

    def close(self):
        self.renderer.close()


def make_renderer(arenas, width: int = 640, height: int = 480, camera: str = TRACK) -> ArenaRenderer:
    return ArenaRenderer(arenas, width, height, camera)
