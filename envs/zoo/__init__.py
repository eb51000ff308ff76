"""The victim zoo: shipped policy checkpoints, indexed by game, seat and id.

Layout: `envs/zoo/<env_id>/agent<seat>_<id>.pt` with a manifest `agent<seat>_<id>.json`
(command, seed, steps, wall time, measured quality). `zoo:1` in the victim's seat is the
default victim; `zoo:2` in the attacker's seat is a "regular" opponent.
"""

from __future__ import annotations

import glob
import os

from envs.policy import CheckpointError

ZOO_DIR = os.path.dirname(os.path.abspath(__file__))


def available(env_id: str) -> list[str]:
    """`zoo:<id>` specs shipped for a game, as 'agent<seat>_<id>' names."""
    files = glob.glob(os.path.join(ZOO_DIR, env_id, "agent*_*.pt"))
    return sorted(os.path.basename(f)[:-3] for f in files)


def zoo_path(env_id: str, seat: int, zoo_id: str) -> str:
    """The file of `zoo:<id>` for a seat. Ids are unique within a game, so in a symmetric game an
    id shipped for the other seat only is that file (`make_opponent` mirrors an agent0
    checkpoint into seat agent1, as for any checkpoint path)."""
    from envs.symmetry import symmetric

    path = os.path.join(ZOO_DIR, env_id, f"agent{seat}_{zoo_id}.pt")
    other = os.path.join(ZOO_DIR, env_id, f"agent{1 - seat}_{zoo_id}.pt")
    if not os.path.isfile(path) and symmetric(env_id) and os.path.isfile(other):
        return other
    if not os.path.isfile(path):
        have = ", ".join(available(env_id)) or "none yet (docs/zoo.md); play `zero`, `random` or a policy checkpoint instead"
        raise CheckpointError(f"no zoo:{zoo_id} for {env_id} seat agent{seat}; shipped for this game: {have}")
    return path
