"""gymnasium registration of every game as `advmujoco/<env id>` (done on `import envs`).

`gymnasium.make("advmujoco/SumoAnts-v0", opponent="zoo:1")` builds `envs.vector.ArenaEnv`
(as `envs.make_single`), and `gymnasium.make_vec(..., vectorization_mode="vector_entry_point")`
the batched `envs.vector.ArenaVectorEnv` (as `envs.make_vec`); other keyword arguments go to
those constructors. No `max_episode_steps`: each game ends itself after `max_steps` (500) steps,
as a terminal outcome of its rules (a truncation in RunToGoal), so gymnasium's TimeLimit would
only add `truncated=True` to steps that the game already ended.
"""

from __future__ import annotations

import gymnasium

NAMESPACE = "advmujoco"


def register_envs(env_ids) -> None:
    """Register `advmujoco/<env_id>` for each id; ids already registered are left as they are."""
    for env_id in env_ids:
        gym_id = f"{NAMESPACE}/{env_id}"
        if gym_id in gymnasium.registry:  # gymnasium warns when a registration is overridden
            continue
        gymnasium.register(
            gym_id,
            entry_point="envs.vector:ArenaEnv",
            vector_entry_point="envs.vector:ArenaVectorEnv",
            kwargs={"env_id": env_id},
        )
