"""Seat symmetry of the symmetric games: one policy for both seats.

In RunToGoal and Sumo, agent1 starts as agent0's copy rotated by pi about the vertical axis,
and the rules are symmetric under that rotation. Observations are in world coordinates, so
agent1's observation rotated by pi (`mirror`) is what agent0 would see in the rotated
situation: a policy trained in seat agent0 plays seat agent1 on mirrored observations
(actions are joint torques and need no change).

Rotation by pi about z negates world x and y components; quaternions are multiplied by
q_pi = (0, 0, 0, 1): the mirrored agent's own orientation by q_pi^-1 (agent1's start
quaternion maps exactly to agent0's) and its opponent's by q_pi (since q_pi^2 = -1, this
keeps the numbers, not only the rotation, equal to those agent0 sees).
"""

from __future__ import annotations

import numpy as np

from envs.games import GAMES
from envs.games.base import QPOS_SIZE, QVEL_SIZE

# the built-in symmetric games (a game's own `symmetric` attribute is what counts: `symmetric`)
SYMMETRIC = tuple(env_id for env_id, g in GAMES.items() if g.symmetric)


def symmetric(env_id: str) -> bool:
    """Whether the game's seats are symmetric (`Game.symmetric`); False for an unknown id."""
    g = GAMES.get(env_id)
    return bool(g and g.symmetric)


def _qpos_map(n: int, inverse: bool):
    """(perm, sign) for a free-joint agent's qpos block of n entries."""
    perm, sign = np.arange(n), np.ones(n)
    sign[[0, 1]] = -1.0
    # q_pi^-1 (x) q = (z, y, -x, -w);  q_pi (x) q = (-z, -y, x, w)
    perm[3:7] = [6, 5, 4, 3]
    sign[3:7] = [1, 1, -1, -1] if inverse else [-1, -1, 1, 1]
    return perm, sign


def _flip(n: int, per: int, idx) -> tuple[np.ndarray, np.ndarray]:
    sign = np.ones((n // per, per))
    sign[:, idx] = -1.0
    return np.arange(n), sign.ravel()


def mirror_map(env_id: str) -> tuple[np.ndarray, np.ndarray]:
    """(perm, sign) such that `obs[..., perm] * sign` rotates a seat-1 observation by pi."""
    if not symmetric(env_id):
        symmetric_ids = ", ".join(e for e in GAMES if symmetric(e))
        raise ValueError(f"{env_id} is not a symmetric game; symmetric ones: {symmetric_ids}")
    game = GAMES[env_id]
    humanoid = game.morphologies[0] == "humanoid"
    nq, nv = QPOS_SIZE[game.morphologies[0]], QVEL_SIZE[game.morphologies[0]]
    blocks = [_qpos_map(nq, inverse=True), _flip(nv, nv, [0, 1])]
    if humanoid:
        blocks += [
            _flip(130, 10, [4, 5, 6, 7]),  # cinert: inertia xz, yz; com offset x, y
            _flip(78, 6, [0, 1, 3, 4]),  # cvel: angular x, y; linear x, y
            _flip(nv, nv, [0, 1]),  # qfrc_actuator: root linear x, y
        ]
    blocks += [_flip(78, 6, [0, 1, 3, 4]), _qpos_map(nq, inverse=False)]  # cfrc_ext, opponent qpos
    blocks += [_flip(n, per, list(idx)) for n, per, idx in game.mirror_flips]
    perm, sign, off = [], [], 0
    for p, s in blocks:
        perm.append(p + off)
        sign.append(s)
        off += len(p)
    return np.concatenate(perm), np.concatenate(sign)


def mirror(env_id: str, obs: np.ndarray) -> np.ndarray:
    perm, sign = mirror_map(env_id)
    return obs[..., perm] * sign


def fold_mirror(policy, env_id: str):
    """A copy of `policy` (a seat-agent0 envs.policy.Policy of the symmetric game env_id) that
    acts on seat agent1's raw observations as the original acts on their mirror image: the
    mirror is folded into the observation statistics and the first layer (`obs[perm] * sign`
    normalised with (mean, var) equals, entry for entry, sign times the raw obs normalised with
    mean'[perm] = sign * mean, var'[perm] = var, and the clip is symmetric). Used to start a
    policy for a seat-1 role of another game (train_zoo --init-policies: a RunToGoalHumans
    runner becomes YouShallNotPass's runner)."""
    import copy

    import torch

    if policy.heading is not None:  # its appended inputs are not in the mirror's map
        raise ValueError("fold_mirror mirrors a game's observation entries; this policy also has heading inputs")
    perm, sign = mirror_map(env_id)
    out = copy.deepcopy(policy)
    s = torch.as_tensor(sign, dtype=torch.float32)
    p = torch.as_tensor(perm)
    with torch.no_grad():
        out.obs_mean[p] = s * policy.obs_mean
        out.obs_var[p] = policy.obs_var
        first = out.actor_mean[0]
        first.weight[:, p] = policy.actor_mean[0].weight * s
    return out
