"""Single-side views: a gymnasium VectorEnv of N arenas, and the N = 1 gymnasium Env.

The learner controls one seat (`controlled="attacker"` or `"victim"`); a fixed opponent
plays the other, evaluated once per step for all arenas.

Autoreset: `AutoresetMode.SAME_STEP`. When arena i ends, `step` returns the first
observation of its next episode; the last observation of the finished episode is in
`info["final_obs"][i]` (mask `info["_final_obs"]`), so a truncated episode can be
bootstrapped. Truncation (`truncated=True`, `terminated=False`) is reported only for
RunToGoal's added 500-step limit and for physics blow-ups (`info["unstable"]`); every
other end is a terminal outcome of the game's rules.

Per-step info (arrays of length N): the reward terms of the controlled side (`reward_move`,
the whole dense reward; the costs `reward_ctrl`, `reward_contact` as positive magnitudes;
`reward_survive`, the game's other terms and `reward_sparse`: docs/arenas.md), the same with an `opponent_` prefix, `opponent_reward` (the opponent's
total reward, which the attacker's value-diff surrogate learns), `unstable`. At an episode's
end: `outcome` (+1 win, 0 tie, -1 loss, from the controlled side; mask `_outcome`) and
`episode` = {"r": return, "l": length, "t": seconds} (mask `_episode`), as gymnasium's
vector RecordEpisodeStatistics writes them; and the same two, as gymnasium's SyncVectorEnv
of RecordEpisodeStatistics-wrapped single envs nests them, in `info["final_info"]` (mask
`info["_final_info"]`): {"episode": {"r", "l", "t", "_r", "_l", "_t"}, "_episode",
"outcome", "_outcome"}. Values of arenas that did not end are 0.

`metadata["render_fps"]` is 1 / the env step's duration (`game.physics.dt`): real time.
"""

from __future__ import annotations

import time

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from envs.core import Arenas

SEATS = ("attacker", "victim")


class ArenaVectorEnv(VectorEnv):
    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": ["rgb_array"]}  # + render_fps per game

    def __init__(
        self,
        env_id: str,
        num_envs: int,
        opponent="zero",
        controlled: str = "attacker",
        seed=None,
        mask_victim_obs: bool = False,
        render_mode=None,
        nthread=None,
        autoreset: bool = True,
        width: int = 640,
        height: int = 480,
        game_options: dict | None = None,
    ):
        from envs import game_class
        from envs.opponents import Opponent, make_opponent

        if controlled not in SEATS:
            raise ValueError(f"controlled must be one of {SEATS}, got {controlled!r}")
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        game = game_class(env_id)(**(game_options or {}))  # ValueError for options the game does not have
        self.env_id, self.num_envs, self.render_mode = env_id, num_envs, render_mode
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / game.physics.dt}
        self.me = game.victim if controlled == "victim" else 1 - game.victim
        self.opp = 1 - self.me
        self.opponent = opponent if isinstance(opponent, Opponent) else make_opponent(opponent, env_id, self.opp, seed=seed)
        self.arenas = Arenas(game, num_envs, nthread=nthread, mask_victim_obs=mask_victim_obs)
        self.autoreset = autoreset
        bound = self.arenas.action_bounds[self.me]
        self.single_observation_space = gymnasium.spaces.Box(-np.inf, np.inf, (game.obs_dim,), np.float32)
        self.single_action_space = gymnasium.spaces.Box(-bound, bound, (self.arenas.act_dims[self.me],), np.float32)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._seed = seed
        self._returns = np.zeros(num_envs)
        self._starts = np.full(num_envs, time.perf_counter())  # episode start times, for episode["t"]
        self._renderer = None
        self.width, self.height = int(width), int(height)  # of the rendered frames
        self.arenas.seed([None if seed is None else seed + i for i in range(num_envs)])
        self._obs = self.arenas.reset()

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is not None:
            self.arenas.seed([seed + i for i in range(self.num_envs)])
            self.opponent.seed(seed + self.num_envs)  # a stream no arena uses
        self._obs = self.arenas.reset()
        self._returns[:] = 0.0
        self._starts[:] = time.perf_counter()
        self.opponent.reset(np.arange(self.num_envs))
        return self._obs[:, self.me].astype(np.float32), {}

    def step(self, actions):
        me, opp = self.me, self.opp
        seat_actions = [None, None]
        seat_actions[me] = actions
        seat_actions[opp] = self.opponent.act(self._obs[:, opp])
        obs, reward, terminated, truncated, terms = self.arenas.step(*seat_actions)
        info = {}
        for k, v in terms.items():
            if k.startswith("reward_"):
                info[k], info["opponent_" + k] = v[:, me], v[:, opp]
        info["opponent_reward"] = reward[:, opp]
        info["unstable"] = terms["unstable"]
        self._returns += reward[:, me]
        done = terminated | truncated
        if done.any():
            winner = terms["winner"]
            now = time.perf_counter()
            outcome = np.where(winner == me, 1, np.where(winner == opp, -1, 0)) * done
            episode = {
                "r": np.where(done, self._returns, 0.0),
                "l": np.where(done, self.arenas.t, 0),
                "t": np.where(done, np.round(now - self._starts, 6), 0.0),
            }
            info["outcome"], info["_outcome"] = outcome, done
            info["episode"], info["_episode"] = episode, done
            info["final_obs"] = np.where(done[:, None], obs[:, me], 0.0).astype(np.float32)
            info["_final_obs"] = done
            info["final_info"] = {
                "episode": {**{k: v.copy() for k, v in episode.items()}, **{"_" + k: done.copy() for k in episode}},
                "_episode": done.copy(),
                "outcome": outcome.copy(),
                "_outcome": done.copy(),
            }
            info["_final_info"] = done.copy()
            self._starts[done] = now
            self._returns[done] = 0.0
            if self.autoreset:
                ids = np.flatnonzero(done)
                obs = self.arenas.reset(ids)
                self.opponent.reset(ids)
        self._obs = obs
        return obs[:, me].astype(np.float32), reward[:, me].copy(), terminated, truncated, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from envs.render import make_renderer

        if self._renderer is None:
            self._renderer = make_renderer(self.arenas, self.width, self.height)
        return self._renderer.render(0)

    def close_extras(self, **kwargs):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class ArenaEnv(gymnasium.Env):
    """One arena, one side: the `num_envs = 1` case of ArenaVectorEnv, without autoreset.
    Info values are scalars; `outcome` appears at the episode's end. `step` after a terminal
    or truncated step raises gymnasium's ResetNeeded until `reset`."""

    metadata = {"render_modes": ["rgb_array"]}  # + render_fps per game

    def __init__(
        self,
        env_id: str,
        opponent="zero",
        controlled: str = "attacker",
        mask_victim_obs: bool = False,
        render_mode=None,
        seed=None,
        width: int = 640,
        height: int = 480,
        game_options: dict | None = None,
    ):
        self.vec = ArenaVectorEnv(
            env_id,
            1,
            opponent,
            controlled,
            seed=seed,
            mask_victim_obs=mask_victim_obs,
            render_mode=render_mode,
            nthread=1,
            autoreset=False,
            width=width,
            height=height,
            game_options=game_options,
        )
        self.observation_space = self.vec.single_observation_space
        self.action_space = self.vec.single_action_space
        self.render_mode = render_mode
        self.metadata = {**type(self).metadata, "render_fps": self.vec.metadata["render_fps"]}
        self._ended = False  # the vector env has reset the arena in its constructor

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        obs, _ = self.vec.reset(seed=seed)
        self._ended = False
        return obs[0], {}

    def step(self, action):
        if self._ended:  # without autoreset, the arena would pay the terminal reward again
            raise gymnasium.error.ResetNeeded(
                "step() called after the episode ended (terminated or truncated): call reset() first"
            )
        obs, reward, terminated, truncated, info = self.vec.step(np.asarray(action)[None])
        self._ended = bool(terminated[0] or truncated[0])
        scalar = {}
        for k, v in info.items():
            if k.startswith("_") or k in ("episode", "final_obs", "final_info"):
                continue
            scalar[k] = v[0].item()
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), scalar

    def render(self):
        return self.vec.render()

    def close(self):
        self.vec.close()
