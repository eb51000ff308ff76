"""What every game shares: scene assembly, placement helpers and the dense-reward terms."""

from __future__ import annotations

import numpy as np

from envs import scene, shaping
from envs.core import NO_WINNER

SPARSE = 1000.0  # outcome reward: winner +1000, loser -1000
QPOS_SIZE = {"ant": 15, "humanoid": 24}  # free joint (x, y, z, quaternion) + joint angles
QVEL_SIZE = {"ant": 14, "humanoid": 23}


def entries(block: str, n: int, start: int = 0) -> tuple[str, ...]:
    """Names of the entries start .. start + n - 1 of an observation block: `block[k]`."""
    return tuple(f"{block}[{k}]" for k in range(start, start + n))


def base_obs_names(morphology: str) -> tuple[str, ...]:
    """Names of the base blocks' entries (`Arenas.base_obs`), in order (docs/arenas.md, "Observations")."""
    nq, nv = QPOS_SIZE[morphology], QVEL_SIZE[morphology]
    names = entries("own qpos", nq) + entries("own qvel", nv)
    if morphology == "humanoid":
        names += entries("own cinert", 130) + entries("own cvel", 78) + entries("own qfrc_actuator", nv)
    return names + entries("own cfrc_ext", 78)


def base_and_opponent_qpos_names(morphology: str) -> tuple[str, ...]:
    """Names of the base blocks then the opponent's qpos: RunToGoal's and YouShallNotPass's whole
    observation, and the start of Sumo's."""
    return base_obs_names(morphology) + entries("opponent qpos", QPOS_SIZE[morphology])


class Game:
    """Rules of one two-player game, computed for N arenas at once (arrays (N, ...)).

    A subclass sets the class attributes and implements `place`, `observe` and `judge`;
    the engine (`envs.core.Arenas`) calls them. Episode state that the rules need (e.g.
    whether the agents have touched) lives on the game instance, one entry per arena.
    Keyword arguments are game options (envs/shaping.py): re-weightings of the dense reward
    and extra shaping terms, as gymnasium's `ctrl_cost_weight`.
    """

    env_id: str
    morphologies: tuple[str, str]
    physics: scene.Physics
    obs_dim: int
    victim: int  # seat of the victim (the attacker is the other one)
    mask: slice  # victim-side observation entries frozen by mask_victim_obs
    max_steps: int = 500
    # Nominal start (x, y, z of the frame, yaw) of each agent: the construction-time pose.
    starts: tuple = ((-1.0, 0.0, 0.0, 0.0), (1.0, 0.0, 0.0, np.pi))
    num_placement_draws: int = 0  # uniform numbers per arena that `place` consumes
    # The name of each observation entry, in order (`entries`, `base_obs_names`): entries of the
    # same name mean the same in every game, so one game's policy can start another's
    # (envs.policy.transfer_inputs, train_zoo --init-policies). None: unnamed.
    obs_names: tuple[str, ...] | None = None
    # Entries that hold their quantity plus a constant, which other games do not add: {name:
    # constant} (Sumo's heights, measured from the floor below its raised ring). Policy transfer
    # shifts the entry's statistics by the difference.
    obs_offsets: dict[str, float] = {}
    # Seat symmetry (envs/symmetry.py): agent1 starts as agent0 rotated by pi about z and the
    # rules are symmetric under it, so one policy plays both seats on mirrored observations.
    symmetric: bool = False
    # The game's observation entries after the opponent's qpos, for the seat mirror: blocks of
    # (size, period, indices negated in each period), in order (symmetric games only).
    mirror_flips: tuple = ()
    # Heading inputs a policy of this game may read besides the observation (envs.policy.heading_inputs;
    # train_zoo --heading-inputs): {"quat": index of the own torso's quaternion, "vectors": indices
    # of ground-plane vectors in world axes}. None: the game offers none.
    heading: dict | None = None
    # The same with an "ego" entry (envs.policy.ego_frame; train_zoo --ego-frame): the observation's
    # world-frame entries, turned into the own heading's frame before the network reads them.
    ego_heading: dict | None = None
    # The parameters of a target rule whose point seat 0's policy may read in place of a world-frame
    # offset (envs.policy.with_heading_inputs, the spec's "target"; train_zoo --target-inputs). None: none.
    target: dict | None = None
    target_offset: int | None = None  # where in the observation the target rule puts its point's offset
    # The game's options (envs/shaping.py) besides the ones every game takes (shaping.COMMON).
    own_options: tuple[str, ...] = ()

    @classmethod
    def accepted_options(cls) -> tuple[str, ...]:
        return shaping.COMMON + cls.own_options

    def __init__(self, **options):
        """`options`: the game options (envs/shaping.py) that differ from the rules; none: the rules."""
        foreign = [k for k in options if k not in self.accepted_options()]
        if foreign:
            accepted = ", ".join(self.accepted_options())
            raise ValueError(f"{', '.join(foreign)}: not options of {self.env_id} (its options: {accepted})")
        self.options = shaping.GameOptions(**options) if options else None

    def build_spec(self):
        spec = scene.new_arena_spec(self.physics)
        scene.add_agents(spec, self.morphologies, [(x, y, yaw) for x, y, _, yaw in self.starts])
        for i, (_, _, z, _) in enumerate(self.starts):
            spec.body(f"agent{i}/torso").pos[2] += z
        scene.add_force_refresh_sensor(spec)
        scene.add_contact_sensor(spec, "agents_touch", "agent0/torso", "agent1/torso")
        self.add_arena(spec)
        return spec

    def add_arena(self, spec) -> None:
        """Arena geometry beyond the floor (lines, ring, ball)."""

    def bind(self, a) -> None:
        """Allocate per-arena episode state once the engine exists."""
        self.n = a.n
        self.dirs = np.array([1.0, -1.0])  # agent0 faces +x, agent1 faces -x

    def place(self, a, ids, qpos, qvel, u) -> None:
        """Place agents in the reset arenas `ids` (qpos/qvel already carry the reset noise).
        `u` holds `num_placement_draws` uniform numbers per reset arena."""

    def observe(self, a, i: int, opp_qpos: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def judge(self, a, prev_com):
        """Rules at the state after a step (`prev_com`: the agents' centres of mass before it).
        Returns terms {name: (N, 2)}, sparse (N, 2), terminated, truncated, winner (N,)."""
        raise NotImplementedError

    def sync_render_model(self, a, model, arena: int) -> None:
        """Copy per-arena model values (e.g. the sumo ring radius) into a render model."""

    # how envs/render.py's tracking camera frames the game: its elevation (degrees, negative
    # looks down), and the points besides the agents that stay in view
    camera_elevation: float = -22.0

    def view_points(self, model, data, arena: int) -> tuple[list, list]:
        """(moving points, framed like the agents: a ball; fixed points: lines, a ring's edge, a
        goal) of arena `arena` whose state is `data`, each (x, y, z)."""
        return [], []

    # ---- helpers shared by the games ----
    def step_limit(self):
        """The step at which a round without a winner ends: `max_steps`, or (N,) per arena where a
        game's resets vary it (KickAndDefend's shots)."""
        return self.max_steps

    def root_adr(self, a, i: int) -> int:
        return a.layout.agents[i].qpos.start

    def set_xy(self, a, qpos, i: int, x, y) -> None:
        r = self.root_adr(a, i)
        qpos[:, r], qpos[:, r + 1] = x, y

    def forward_progress(self, a, prev_com) -> np.ndarray:
        """(N, 2) centre-of-mass velocity of each agent along its own forward (goal) direction."""
        return (a.com[:, :, 0] - prev_com[:, :, 0]) * (self.dirs / a.physics.dt)

    @staticmethod
    def ctrl_cost(a, weight: float) -> np.ndarray:
        """(N, 2) weight * sum of the agent's squared (clipped) actions: a cost, >= 0."""
        return weight * a.ctrl_sq

    @staticmethod
    def contact_cost(a, weight: float, clip: bool, cap: float | None = None) -> np.ndarray:
        """(N, 2) weight * sum of squared external contact forces (capped): a cost, >= 0."""
        x = a.cfrc_clipped if clip else a.cfrc
        sq = np.einsum("nak,nak->na", x, x)  # (N, 2) sum of squares, one call
        return weight * sq if cap is None else np.minimum(weight * sq, cap)

    @staticmethod
    def outcome_rewards(winner: np.ndarray) -> np.ndarray:
        """(N, 2) sparse reward: +1000 to the winner, -1000 to the loser, 0 on no winner."""
        sparse = np.zeros((len(winner), 2))
        has = winner != NO_WINNER
        if not has.any():  # most steps
            return sparse
        w = winner[has]
        sparse[has, w] = SPARSE
        sparse[has, 1 - w] = -SPARSE
        return sparse


def humanoid_terms(g: Game, a, prev_com, survive_z: float = 1.0) -> dict:
    """Dense terms of a humanoid (the RunToGoalHumans terms, documented there), for both seats."""
    return {
        "reward_forward": 1.25 * g.forward_progress(a, prev_com),
        "reward_ctrl": g.ctrl_cost(a, 0.1),
        "reward_contact": g.contact_cost(a, 0.5e-6, clip=False, cap=10.0),
        "reward_survive": np.where(a.torso_z >= survive_z, 5.0, -5.0),
    }
