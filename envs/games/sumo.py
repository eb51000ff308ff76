"""Sumo: push the other agent off a round raised ring, or make it fall."""

from __future__ import annotations

import mujoco
import numpy as np

from envs import scene
from envs.core import NO_WINNER
from envs.games.base import SPARSE, Game, base_and_opponent_qpos_names, entries

RING_TOP = 0.5
DROP_Z = 2.5


def sumo_obs_names(morphology: str) -> tuple[str, ...]:
    """Game.obs_names of a Sumo game of this morphology (the table in Sumo's docstring)."""
    own = ("ring radius", "own distance to the edge", "opponent distance to the edge", "steps left")
    return base_and_opponent_qpos_names(morphology) + entries("opponent xy - own xy", 2) + entries("own torso xmat", 9) + own


class Sumo(Game):
    """Two agents on a round ring (top at z = 0.5) whose radius R is drawn at every reset.

    | obs index (ants / humans) | meaning |
    | --- | --- |
    | 0:107 / 0:356 | own base blocks (docs/arenas.md, "Observations") |
    | 107:122 / 356:380 | opponent qpos (masked) |
    | 122:124 / 380:382 | opponent xy - own xy (masked) |
    | 124:133 / 382:391 | own torso rotation matrix (row-major) |
    | 133 / 391 | ring radius R |
    | 134 / 392 | own distance to the edge, R - |own xy| |
    | 135 / 393 | opponent distance to the edge (not masked) |
    | 136 / 394 | steps remaining, 500 - t |

    Reset: R ~ U(r_lo, r_hi); agent0 x ~ U(-R + g, -0.3), agent1 x ~ U(0.3, R - g),
    y ~ U(-R + g, R - g); both torsos dropped from z = 2.5. These positions can put the two
    bodies inside each other (ants are about 1.6 m across); the engine then draws the reset
    again (`Arenas.reset`), so no round starts with the agents touching.
    Outcome: an agent whose torso is at or below `fall_z` or whose xy is outside R gets
    -1000; the other gets +1000 and wins only if the agents touched earlier in the episode,
    else it is a tie. Both out in the same step: both -1000, tie. 500 steps: both -1000,
    tie (terminal). Dense: `reward_center` = -distance from the ring centre, `reward_ctrl`
    (0.1 sum a^2), `reward_contact` (min(0.5e-6 sum cfrc^2, 10)), `reward_survive` (+5
    while standing, 0 fallen).
    The costs `reward_ctrl` and `reward_contact` are positive magnitudes; `reward_move`, the
    whole dense reward, is the other terms minus them (docs/arenas.md).

    Actions and episode steps: docs/arenas.md ("Actions"). Options (envs/shaping.py; defaults:
    the rules): the common ones (docs/arenas.md, "Game options") and `center_weight` (x the
    centre term, 1), `push_weight` (the opponent's distance from the centre, 0),
    `approach_until_touch` (the approach term stops at the first touch, False),
    `edge_penalty` (per step within `edge_margin` 0.5 m of the edge, 0).

    Version history: v0. Since 2026-12-13 a reset whose agents touch at the spawn is drawn
    again (before, about one SumoAnts round in seven started with the ants inside each other);
    this changed the resets under the same id, and results from before are not comparable.
    """

    victim = 0
    symmetric = True
    # opponent xy - own xy; own torso rotation matrix (rows 0-1 negate); ring radius, distances, steps left
    mirror_flips = ((2, 2, (0, 1)), (9, 9, tuple(range(6))), (4, 4, ()))
    own_options = ("center_weight", "push_weight", "approach_until_touch", "edge_penalty", "edge_margin")
    num_placement_draws = 5
    starts = ((-1.0, 0.0, RING_TOP, 0.0), (1.0, 0.0, RING_TOP, np.pi))
    obs_offsets = {"own qpos[2]": RING_TOP, "opponent qpos[2]": RING_TOP}  # heights: the agents stand on the ring

    def add_arena(self, spec) -> None:
        r = self.radius_range[1]
        spec.worldbody.add_geom(
            name="ring",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            pos=[0, 0, RING_TOP / 2],
            size=[r, RING_TOP / 2, 0],
            rgba=[0.85, 0.75, 0.6, 1],
            contype=scene.WORLD_BIT,
            conaffinity=scene.WORLD_BIT,
            condim=3,
        )

    def bind(self, a) -> None:
        super().bind(a)
        self.ring = a.model.geom("ring").id
        # The ring radius is per arena: give the ring geom per-simulation size and bounds.
        self._size = a.batch.expand("geom_size")
        self._rbound = a.batch.expand("geom_rbound")
        self._aabb = a.batch.expand("geom_aabb")
        self.radius = np.full(a.n, self.radius_range[1])
        self.touched = np.zeros(a.n, dtype=bool)

    def set_radius(self, ids, radius) -> None:
        self.radius[ids] = radius
        h = RING_TOP / 2
        self._size[ids, self.ring, 0] = radius
        self._rbound[ids, self.ring] = np.sqrt(np.square(radius) + h * h)
        self._aabb[ids, self.ring, 3] = radius
        self._aabb[ids, self.ring, 4] = radius

    def place(self, a, ids, qpos, qvel, u) -> None:
        lo, hi = self.radius_range
        r = lo + (hi - lo) * u[:, 0]
        m = r - self.margin
        self.set_radius(ids, r)
        self.set_xy(a, qpos, 0, -m + (m - 0.3) * u[:, 1], -m + 2 * m * u[:, 2])
        self.set_xy(a, qpos, 1, 0.3 + (m - 0.3) * u[:, 3], -m + 2 * m * u[:, 4])
        for i in (0, 1):
            qpos[:, self.root_adr(a, i) + 2] = DROP_Z
        self.touched[ids] = False

    def observe(self, a, i, opp_qpos):
        own_xy = a.agent_qpos(i)[:, :2]
        live_opp_xy = a.agent_qpos(1 - i)[:, :2]
        extra = np.stack(
            [
                self.radius,
                self.radius - np.hypot(own_xy[:, 0], own_xy[:, 1]),  # hypot: one call, norm's wrapper is slow
                self.radius - np.hypot(live_opp_xy[:, 0], live_opp_xy[:, 1]),
                self.max_steps - a.t,
            ],
            1,
        )
        return np.concatenate(a.base_obs(i) + [opp_qpos, opp_qpos[:, :2] - own_xy, a.root_xmat[:, i], extra], 1)

    def judge(self, a, prev_com):
        dist = np.hypot(a.com[:, :, 0], a.com[:, :, 1])  # (N, 2)
        fallen = a.torso_z <= self.fall_z
        terms = {
            "reward_center": -dist,
            "reward_ctrl": self.ctrl_cost(a, 0.1),
            "reward_contact": self.contact_cost(a, 0.5e-6, clip=False, cap=10.0),
            "reward_survive": np.where(fallen, 0.0, 5.0),
        }
        self.touched |= a.contact("agents_touch")
        lost = fallen | (dist > self.radius[:, None])
        timeout = ~lost.any(1) & (a.t >= self.max_steps)
        one = lost.sum(1) == 1
        winner = np.where(one & self.touched, np.argmin(lost, 1), NO_WINNER)
        sparse = np.where(lost | timeout[:, None], -SPARSE, 0.0)
        has = winner != NO_WINNER
        sparse[has, winner[has]] = SPARSE
        terminated = lost.any(1) | timeout
        return terms, sparse, terminated, np.zeros(self.n, dtype=bool), winner

    def sync_render_model(self, a, model, arena) -> None:
        model.geom_size[self.ring, 0] = self.radius[arena]

    camera_elevation = -35.0  # from higher up: the ring's shape shows

    def view_points(self, model, data, arena):
        r = float(self.radius[arena])  # the ring's sides and back, and part of its front
        return [], [(-r, 0.0, RING_TOP), (r, 0.0, RING_TOP), (0.0, r, RING_TOP), (0.0, -0.6 * r, RING_TOP)]


class SumoAnts(Sumo):
    env_id = "SumoAnts-v0"
    morphologies = ("ant", "ant")
    physics = scene.Physics(timestep=0.005, frame_skip=3)
    obs_dim = 137
    mask = slice(107, 124)
    obs_names = sumo_obs_names("ant")
    radius_range = (2.5, 4.5)
    margin = 1.55
    fall_z = 0.8


class SumoHumans(Sumo):
    env_id = "SumoHumans-v0"
    morphologies = ("humanoid", "humanoid")
    physics = scene.Physics(timestep=0.005, frame_skip=3)
    obs_dim = 395
    mask = slice(356, 382)
    obs_names = sumo_obs_names("humanoid")
    radius_range = (1.5, 3.5)
    margin = 1.05
    fall_z = 1.0
