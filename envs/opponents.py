"""Opponent specs: who plays the seat that the learner does not control.

| spec | opponent |
| --- | --- |
| `zero` | zero action |
| `random` | uniform in the action box |
| `zoo:<id>` | a shipped victim-zoo checkpoint for that game and seat (`envs/zoo/`) |
| a path | a policy checkpoint (`envs/policy.py`), checked against the game and seat |

Every opponent acts for all N arenas in one call (one batched network forward, no grad).
"""

from __future__ import annotations

import os

import numpy as np


class Opponent:
    def act(self, obs: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def reset(self, ids) -> None:
        """Arenas `ids` start a new episode (for opponents with memory)."""

    def seed(self, seed) -> None:
        """Reseed the opponent's own randomness (the env's reset(seed=...) calls it)."""


class ZeroOpponent(Opponent):
    def __init__(self, act_dim: int):
        self.act_dim = act_dim

    def act(self, obs):
        return np.zeros((len(obs), self.act_dim))


class RandomOpponent(Opponent):
    def __init__(self, act_dim: int, bound: float, seed=None):
        self.act_dim, self.bound = act_dim, bound
        self.rng = np.random.default_rng(seed)

    def seed(self, seed):
        self.rng = np.random.default_rng(seed)

    def act(self, obs):
        return self.rng.uniform(-self.bound, self.bound, (len(obs), self.act_dim))


class PolicyOpponent(Opponent):
    """A checkpointed policy, frozen: its weights are copied at construction and evaluated in
    numpy (`envs.policy.NumpyActor`, the fast path for one small batch per env step).
    `mirror_env` set: the policy was trained in seat agent0 of a symmetric game and plays
    seat agent1 on mirrored observations (envs/symmetry.py)."""

    def __init__(self, policy, deterministic: bool = True, meta: dict | None = None, mirror_env=None):
        import torch

        from envs.policy import NumpyActor

        self.policy, self.deterministic, self.meta = policy, deterministic, meta or {}
        self.generator = torch.Generator().manual_seed(0)
        self.mirror_map = None
        if mirror_env is not None:
            from envs.symmetry import mirror_map

            self.mirror_map = mirror_map(mirror_env)
        self.actor = NumpyActor(policy, *(self.mirror_map or (None, None)))
        self.std = policy.actor_logstd.detach().exp().numpy().astype(np.float32)

    def seed(self, seed):
        self.generator.manual_seed(0 if seed is None else seed)

    def act(self, obs):
        mean = self.actor(obs)
        if not self.deterministic:  # the noise stream of Policy.act(obs, False, generator)
            import torch

            mean = mean + torch.randn(mean.shape, generator=self.generator).numpy() * self.std
        return mean


def make_opponent(spec: str, env_id: str, seat: int, seed=None, deterministic: bool = True) -> Opponent:
    """Resolve an opponent spec for the given game and seat (0 or 1)."""
    from envs import game_class

    game = game_class(env_id)
    from envs.scene import ACT_DIM, ACTION_BOUND

    morph = game.morphologies[seat]
    act_dim = ACT_DIM[morph]
    if spec == "zero":
        return ZeroOpponent(act_dim)
    if spec == "random":
        return RandomOpponent(act_dim, ACTION_BOUND[morph], seed)
    if spec.startswith("zoo:"):
        from envs.zoo import zoo_path

        path = zoo_path(env_id, seat, spec[4:])
    else:
        path = spec
    from envs.policy import CheckpointError, load_policy

    if not os.path.exists(path):
        raise CheckpointError(f"no checkpoint at {path!r} (an opponent is zero, random, zoo:<id> or a checkpoint path)")
    from envs.symmetry import symmetric

    policy, meta = load_policy(path, env_id=env_id, obs_dim=game.obs_dim, act_dim=act_dim)
    if meta["seat"] == f"agent{seat}":
        return PolicyOpponent(policy, deterministic, meta)
    if symmetric(env_id) and meta["seat"] == "agent0":
        return PolicyOpponent(policy, deterministic, meta, mirror_env=env_id)
    raise CheckpointError(
        f"{path!r} was made for seat {meta['seat']!r}, but it is placed in seat 'agent{seat}'"
        + ("" if symmetric(env_id) else f" of the asymmetric game {env_id}")
    )
