"""The two-player view: one arena as a PettingZoo ParallelEnv (agents `agent0`, `agent1`)."""

from __future__ import annotations

import gymnasium
import numpy as np
from gymnasium.error import ResetNeeded
from pettingzoo import ParallelEnv

from envs.core import NO_WINNER, Arenas

AGENTS = ("agent0", "agent1")


class TwoPlayerEnv(ParallelEnv):
    """Both seats of one arena. Rewards are `reward_sparse + reward_move`; each agent's info
    has every reward term (`reward_*`, docs/arenas.md), `unstable`, and at the end of an
    episode `winner` ("agent0", "agent1" or None). Agents leave `agents` when it ends; `step`
    before `reset`, or after the end, raises gymnasium's ResetNeeded."""

    def __init__(
        self,
        env_id: str,
        render_mode=None,
        mask_victim_obs: bool = False,
        width: int = 640,
        height: int = 480,
        game_options: dict | None = None,
    ):
        from envs import game_class

        game = game_class(env_id)(**(game_options or {}))  # ValueError for options the game does not have
        self.metadata = {
            "name": env_id,
            "render_modes": ["rgb_array"],
            "is_parallelizable": True,
            "render_fps": 1.0 / game.physics.dt,
        }  # real time
        self.render_mode = render_mode
        self.arenas = Arenas(game, 1, nthread=1, mask_victim_obs=mask_victim_obs)
        self.possible_agents = list(AGENTS)
        self.agents = []
        self._obs_spaces = {a: gymnasium.spaces.Box(-np.inf, np.inf, (game.obs_dim,), np.float32) for a in AGENTS}
        self._act_spaces = {
            a: gymnasium.spaces.Box(-b, b, (d,), np.float32)
            for a, b, d in zip(AGENTS, self.arenas.action_bounds, self.arenas.act_dims)
        }
        self._renderer = None
        self.width, self.height = int(width), int(height)  # of the rendered frames

    def observation_space(self, agent):
        return self._obs_spaces[agent]

    def action_space(self, agent):
        return self._act_spaces[agent]

    def _obs_dict(self, obs):
        return {a: obs[0, i].astype(np.float32) for i, a in enumerate(AGENTS)}

    def reset(self, seed=None, options=None):
        if seed is not None:
            self.arenas.seed([seed])
        self.agents = list(AGENTS)
        obs = self.arenas.reset()
        return self._obs_dict(obs), {a: {} for a in AGENTS}

    def step(self, actions):
        if not self.agents:  # stepping on would replay the last step's outcome (and its reward)
            raise ResetNeeded("step() called before reset() or after the episode ended: call reset() first")
        missing = [a for a in AGENTS if a not in actions]
        if missing:
            raise ValueError(f"step needs an action for every agent; missing {missing}")
        obs, reward, terminated, truncated, info = self.arenas.step(*[np.asarray(actions[a])[None] for a in AGENTS])
        infos = {}
        for i, a in enumerate(AGENTS):
            infos[a] = {k: float(v[0, i]) for k, v in info.items() if k.startswith("reward_")}
            infos[a]["unstable"] = bool(info["unstable"][0])
        done = bool(terminated[0] or truncated[0])
        if done:
            w = int(info["winner"][0])
            for a in AGENTS:
                infos[a]["winner"] = None if w == NO_WINNER else AGENTS[w]
            self.agents = []
        return (
            self._obs_dict(obs),
            {a: float(reward[0, i]) for i, a in enumerate(AGENTS)},
            {a: bool(terminated[0]) for a in AGENTS},
            {a: bool(truncated[0]) for a in AGENTS},
            infos,
        )

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from envs.render import make_renderer

        if self._renderer is None:
            self._renderer = make_renderer(self.arenas, self.width, self.height)
        return self._renderer.render(0)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
